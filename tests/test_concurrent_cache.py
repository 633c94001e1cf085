"""Two kitti-seg runs sharing one --cache folder at the same time: both results equal a single
run's, and the cache they leave is whole (every entry and label PNG byte-equal to the single
run's, no temporary file)."""
from __future__ import annotations

import json
import subprocess

import pytest

from _long_scene import (check_cache_intact, compared_parts, distinct_images, kitti_seg_args,
                         write_street)


@pytest.fixture(scope="module")
def street(tmp_path_factory):
    return write_street(tmp_path_factory.mktemp("street"), 60, (64, 224))


def _files(cache):
    return {str(p.relative_to(cache)): p.read_bytes() for p in sorted(cache.rglob("*"))
            if p.is_file()}


def test_two_runs_on_one_cache(street, tmp_path):
    single = subprocess.run(kitti_seg_args(street, tmp_path / "alone", labeler=True),
                            capture_output=True, text=True, timeout=120)
    assert single.returncode == 0, single.stderr
    reference = json.loads(single.stdout)
    shared = tmp_path / "shared"
    procs = [subprocess.Popen(kitti_seg_args(street, shared, tmp_path / f"r{i}.json",
                                             labeler=True),
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
             for i in range(2)]
    outs = [p.communicate(timeout=120) for p in procs]
    for proc, (_, err) in zip(procs, outs):
        assert proc.returncode == 0, err
    results = [json.loads((tmp_path / f"r{i}.json").read_text()) for i in range(2)]
    for result, (out, _) in zip(results, outs):
        assert json.loads(out) == result
        assert compared_parts(result) == compared_parts(reference)
        assert result["stats"]["cache_corrupt"] == 0
    # together they computed at least every entry once (a race may compute one twice)
    assert sum(r["stats"]["model_runs"] for r in results) >= reference["stats"]["model_runs"]
    print("model runs of the two:", [r["stats"]["model_runs"] for r in results],
          "alone:", reference["stats"]["model_runs"])
    entries, labels = check_cache_intact(shared, street.hw)
    assert (entries, labels) == check_cache_intact(tmp_path / "alone", street.hw)
    assert labels == distinct_images(street.kitti)  # one label entry per image content
    assert _files(shared) == _files(tmp_path / "alone")
