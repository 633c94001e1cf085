"""Shared test fixtures. Real data lives in ../shared/fixtures (never copied into the repo)."""
from __future__ import annotations

from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
SHARED_FIXTURES = REPO.parent / "shared" / "fixtures"


@pytest.fixture(scope="session")
def shared_fixtures() -> Path:
    """../shared/fixtures; the test is skipped when it is absent."""
    if not SHARED_FIXTURES.is_dir():
        pytest.skip("../shared/fixtures is absent")
    return SHARED_FIXTURES


@pytest.fixture(scope="session")
def tiny_street(tmp_path_factory) -> Path:
    """A 3-frame 160x48 synthetic street (``vlrc-eval synth``, 256 LiDAR columns, seed 0), read
    only: its GT dump, LiDAR and calibration (pointmap, make-gt kitti-depth, their conformance
    rows)."""
    from vlrc_eval.protocols.synth import SynthConfig, SynthJob, run as synth

    root = tmp_path_factory.mktemp("tiny_street")
    synth(SynthJob(root, SynthConfig(frames=3, width=160, height=48, lidar_azimuth=256,
                                     seed=0)))
    return root
