"""An interrupted run (SIGINT or SIGTERM mid-sequence) leaves no partial output behind."""
from __future__ import annotations

import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from _depth_data import write_npy


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_killed_depth_run_leaves_nothing(tmp_path, sig):
    rng = np.random.default_rng(0)
    frames = [rng.uniform(1, 50, (375, 1242)).astype(np.float32) for _ in range(4)]
    gt = write_npy(tmp_path / "gt", frames * 60)  # 240 frames: a couple of seconds of work
    pred = write_npy(tmp_path / "pred", frames * 60)
    out = tmp_path / "res" / "depth.json"
    out.parent.mkdir()
    proc = subprocess.Popen([sys.executable, "-m", "vlrc_eval", "depth", "--gt", str(gt),
                             "--pred", str(pred), "--save-vis", str(tmp_path / "vis"),
                             "-o", str(out)], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)
    deadline = time.time() + 60
    while time.time() < deadline and not any((tmp_path / "vis").rglob("*.png")):
        time.sleep(0.05)
    proc.send_signal(sig)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    assert "interrupted" in err and "Traceback" not in err
    assert list(out.parent.iterdir()) == []
    leftovers = [p for p in (tmp_path / "vis").rglob("*") if ".tmp" in p.name]
    assert leftovers == []
