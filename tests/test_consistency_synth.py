"""Done-when of the consistency score on the synthetic street of ``vlrc-eval synth``: the exact
geometry scores lower than every degraded dump on both scores, monotonically with pose noise."""
from __future__ import annotations

import pytest

from _synth_dumps import BROKEN, NOISE, make_street
from vlrc_eval.protocols.consistency import ConsistencyConfig, ConsistencyJob, run


@pytest.fixture(scope="module")
def scored(tmp_path_factory):
    root = tmp_path_factory.mktemp("synth_street")
    dumps = make_street(root)
    model = root / "models" / "synth_clip.onnx"
    config = ConsistencyConfig(pairs="window", window=4, photometric=True, pixel_stride=2)
    return {name: run(ConsistencyJob(kitti=root, pred=path, model=model, cache=root / "cache",
                                     config=config)).metrics
            for name, path in dumps.items()}


@pytest.mark.parametrize("key", ["vlrc", "photometric"])
def test_exact_geometry_scores_lowest(scored, key):
    exact = scored["exact"][key]
    for name, metrics in scored.items():
        if name != "exact":
            assert exact < metrics[key], (key, name, exact, metrics[key])


@pytest.mark.parametrize("key", ["vlrc", "photometric"])
def test_monotonic_in_pose_noise(scored, key):
    values = [scored["exact"][key]] + [scored[f"noise-{s}"][key] for s in NOISE]
    assert all(a < b for a, b in zip(values, values[1:])), (key, values)


def test_broken_conventions_score_far_worse(scored):
    for name in BROKEN:
        for key in ("vlrc", "photometric"):
            assert scored[name][key] > 1.5 * scored["exact"][key], (name, key)
