"""Every 3D benchmark preset (protocols/seg3d.toml) against the public list it cites, class by
class and id by id. The lists are in tests/_bench3d_lists.py, copied from: ScanNet
BenchmarkScripts ScanNet200/scannet200_constants.py and scannet200_splits.py,
3d_evaluation/evaluate_semantic_instance.py (ScanNet/ScanNet), OpenScene
dataset/label_constants.py (pengsongyou/openscene)."""
from __future__ import annotations

import numpy as np
import pytest

import _bench3d_lists as L
from vlrc_eval.errors import ConfigError, FileFormatError
from vlrc_eval.protocols.bench3d import benchmark, benchmark_names


def test_every_preset_is_listed_here():
    assert benchmark_names() == ["scannet20", "scannet200", "matterport21", "matterport40",
                                 "matterport80", "matterport160", "nuscenes16"]


def test_scannet20_against_scannet200_constants():
    b = benchmark("scannet20")
    assert b.ids == L.SCANNET20_IDS and b.classes == L.SCANNET20_LABELS
    assert b.instance_ids == L.SCANNET20_INSTANCE_IDS  # evaluate_semantic_instance.py
    assert b.mean == "present" and b.max_id == 40 and b.gt_unlisted == "ignore"


def test_scannet200_against_constants_and_splits():
    b = benchmark("scannet200")
    assert b.ids == L.SCANNET200_IDS and b.classes == L.SCANNET200_LABELS
    excluded = tuple(i for c, i in zip(b.classes, b.ids) if c in b.instance_excluded)
    assert excluded == L.SCANNET200_PANOPTIC_IDS  # wall 1, floor 3
    g = b.group_map
    assert g["head"] == L.HEAD and g["common"] == L.COMMON and g["tail"] == L.TAIL
    assert sorted(g["head"] + g["common"] + g["tail"]) == sorted(b.classes)
    assert b.max_id == 1191


@pytest.mark.parametrize("name,expected", [
    ("matterport21", L.MATTERPORT_21), ("matterport40", L.MATTERPORT_40),
    ("matterport80", L.MATTERPORT_80), ("matterport160", L.MATTERPORT_160),
    ("nuscenes16", L.NUSCENES_16)])
def test_openscene_lists(name, expected):
    b = benchmark(name)
    assert b.classes == expected
    assert b.ids == tuple(range(len(expected)))  # OpenScene: class i has id i
    assert b.ignore_id == 255 and b.mean == "all" and b.gt_unlisted == "error"
    assert set(b.instance_excluded) <= set(b.classes)


def test_id_maps():
    b = benchmark("scannet20")
    assert b.pred_index(np.array([1, 39, 13, 0]), "x").tolist() == [0, 19, 20, 20]
    assert b.gt_index(np.array([1, 39, 13, 0, 1191]), "x").tolist() == [0, 19, -1, -1, -1]
    with pytest.raises(FileFormatError, match="unknown label id 41"):
        b.pred_index(np.array([1, 41]), "scene0000_00.txt")
    m = benchmark("matterport21")
    assert m.gt_index(np.array([0, 20, 255]), "x").tolist() == [0, 20, -1]
    with pytest.raises(FileFormatError, match="unknown label id 21"):
        m.gt_index(np.array([0, 21]), "x")


def test_unknown_benchmark():
    with pytest.raises(ConfigError, match="--benchmark: expected one of scannet20"):
        benchmark("scannet21")
