"""The synthetic street is the same, byte for byte, whatever the CPU (docs/reproducibility.md,
"The synthetic street on another CPU").

What a CPU changes, and how each is exercised here on one machine:
- BLAS kernels (OpenBLAS picks Haswell / SkylakeX / Zen / Sandybridge kernels by CPU: FMA or
  not, other summation orders): ``OPENBLAS_CORETYPE=Sandybridge`` in a subprocess. Before the
  fix, this alone changed every Velodyne file of an 8-frame street.
- numpy's SIMD dispatch: ``NPY_DISABLE_CPU_FEATURES`` (AVX-512, AVX2, FMA3 off) in the same
  subprocess, with one thread for OpenMP and numba.
- Embree's float32 kernels (chosen by CPU, not settable through Open3D): every ray handed to
  Embree is moved by one float32 ulp, which changes some of its first hits at edges (counted,
  so the test shows it bites). Before the fix, this changed 34 of an 8-frame street's files.
"""
from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from test_synth_layout import digests as synth_digests
from vlrc_eval.protocols.synth import job_from_options, run
from vlrc_eval.synth import raycast

SIZE = dict(frames=4, width=200, height=64, lidar_azimuth=512)


def digests(root: Path) -> dict[str, str]:
    """sha256 of every file the street holds (images, labels, depth, LiDAR, poses, mesh) but
    synth.json, whose stats hold timings."""
    return {k: v for k, v in synth_digests(root).items() if k != "synth.json"}


@pytest.fixture(scope="module")
def reference(tmp_path_factory) -> dict[str, str]:
    out = tmp_path_factory.mktemp("cross_cpu") / "ref"
    run(job_from_options(out, **SIZE))
    return digests(out)


def test_one_ulp_of_embree_changes_no_byte(reference, tmp_path, monkeypatch):
    proposed = raycast.Renderer._embree
    moved = {"rays": 0, "changed": 0}

    def jittered(self, origins, directions):
        d = np.asarray(directions, np.float32)
        d = np.nextafter(d, np.where(d >= 0, np.float32(np.inf), np.float32(-np.inf)))
        out = proposed(self, origins, d.astype(np.float64))
        moved["rays"] += len(out)
        moved["changed"] += int((out != proposed(self, origins, directions)).sum())
        return out

    monkeypatch.setattr(raycast.Renderer, "_embree", jittered)
    run(job_from_options(tmp_path / "jit", **SIZE))
    assert moved["changed"] > 0, "the jitter changed none of Embree's hits: it tests nothing"
    assert digests(tmp_path / "jit") == reference


def test_other_blas_kernels_and_no_simd_change_no_byte(reference, tmp_path):
    env = dict(os.environ, OPENBLAS_CORETYPE="Sandybridge", OMP_NUM_THREADS="1",
               NUMBA_NUM_THREADS="1",
               NPY_DISABLE_CPU_FEATURES="AVX512F AVX512CD AVX512_SKX AVX512_CLX AVX512_CNL "
               "AVX512_ICL AVX512_SPR AVX2 FMA3")
    code = ("import sys; from vlrc_eval.protocols.synth import job_from_options, run; "
            f"run(job_from_options(sys.argv[1], **{SIZE!r}))")
    done = subprocess.run([sys.executable, "-c", code, str(tmp_path / "other")], env=env,
                          capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr[-2000:]
    assert digests(tmp_path / "other") == reference
