"""SemanticKITTI labels: the mapping table, the reader, the synth's .label files and
``label-agreement`` against a plain computation."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from vlrc_eval.cityscapes import CLASSES, IGNORE
from vlrc_eval.errors import ConfigError, FileFormatError, IncompatibleStateError
from vlrc_eval.datasets.semantic_kitti import (label_file, learning_map, train_ids,
                                               unscored_class_names)
from vlrc_eval.io.semantic_kitti import instance_ids, read_label_file, semantic_ids

REPO = Path(__file__).resolve().parents[1]
TABLE_TEXT = (REPO / "protocols" / "semantic_kitti.toml").read_text(encoding="utf-8")

# SemanticKITTI's label list (semantic-kitti.yaml 'labels'), typed from the public file
SEMANTIC_KITTI_NAMES = {
    0: "unlabeled", 1: "outlier", 10: "car", 11: "bicycle", 13: "bus", 15: "motorcycle",
    16: "on-rails", 18: "truck", 20: "other-vehicle", 30: "person", 31: "bicyclist",
    32: "motorcyclist", 40: "road", 44: "parking", 48: "sidewalk", 49: "other-ground",
    50: "building", 51: "fence", 52: "other-structure", 60: "lane-marking", 70: "vegetation",
    71: "trunk", 72: "terrain", 80: "pole", 81: "traffic-sign", 99: "other-object",
    252: "moving-car", 253: "moving-bicyclist", 254: "moving-person",
    255: "moving-motorcyclist", 256: "moving-on-rails", 257: "moving-bus",
    258: "moving-truck", 259: "moving-other-vehicle"}
# the issue's grouping, by Cityscapes class name (None = not scored)
EXPECTED = {
    "road": [40, 60], "sidewalk": [48], "building": [50], "fence": [51], "pole": [80],
    "traffic sign": [81], "vegetation": [70, 71], "terrain": [72], "person": [30, 254],
    "rider": [31, 32, 253, 255], "car": [10, 252], "truck": [18, 258], "motorcycle": [15],
    "bicycle": [11],
    None: [0, 1, 13, 16, 20, 44, 49, 52, 99, 256, 257, 259]}


@pytest.fixture(scope="module")
def table():
    return learning_map(TABLE_TEXT)


def test_table_lists_every_semantic_kitti_id_once_with_its_name(table):
    assert table.names == SEMANTIC_KITTI_NAMES
    assert "semantic-kitti.yaml" in table.source


def test_table_groups_as_the_issue_and_semantic_kitti_learning_map(table):
    for name, ids in EXPECTED.items():
        train_id = IGNORE if name is None else CLASSES.index(name)
        assert table.sources_of(train_id) == sorted(ids), name
    assert unscored_class_names(table) == ["wall", "traffic light", "sky", "bus", "train"]
    # an id outside SemanticKITTI's list is not silently ignored
    assert table.lut[7] == -1 and table.lut[260] == -1


def test_shipped_table_is_the_repository_file():
    """The packaged table (vlrc_eval.presets) is the one in protocols/."""
    from importlib import resources

    shipped = resources.files("vlrc_eval.presets").joinpath("semantic_kitti.toml")
    if shipped.read_text(encoding="utf-8") != TABLE_TEXT:
        pytest.skip("the installed presets are another checkout's (editable install)")
    assert learning_map().names == SEMANTIC_KITTI_NAMES


def test_reader_masks_instance_bits_and_maps(table, tmp_path):
    raw = np.array([40 | (7 << 16), 60, 252 | (3 << 16), 99, 1, 71 | (65535 << 16)], "<u4")
    path = tmp_path / "000000.label"
    raw.tofile(path)
    got = read_label_file(path, 6)
    assert got.dtype == np.uint32 and np.array_equal(got, raw)
    assert semantic_ids(got).tolist() == [40, 60, 252, 99, 1, 71]
    assert instance_ids(got).tolist() == [7, 0, 3, 0, 0, 65535]
    assert train_ids(got, path, table).tolist() == [0, 0, 13, 255, 255, 8]


def test_wrong_point_count_names_the_scan(tmp_path):
    path = label_file(tmp_path, "00", 3)
    path.parent.mkdir(parents=True)
    np.zeros(5, "<u4").tofile(path)
    with pytest.raises(FileFormatError, match=r"000003\.label.*6 labels.*found 20 bytes"):
        read_label_file(path, 6)
    path.write_bytes(b"\0" * 7)
    with pytest.raises(FileFormatError, match=r"000003\.label.*found 7 bytes"):
        read_label_file(path, 6)
    with pytest.raises(FileFormatError, match=r"000004\.label.*no such file"):
        read_label_file(label_file(tmp_path, "00", 4), 6)


def test_unknown_semantic_id_is_an_error(table, tmp_path):
    with pytest.raises(FileFormatError, match=r"x\.label.*id\(s\) 7, 300"):
        train_ids(np.array([40, 7, 300 | (1 << 16)], np.uint32), "x.label", table)


def test_synth_writes_semantic_kitti_labels(street, table):
    from vlrc_eval.io.kitti import read_velodyne
    from vlrc_eval.synth.lidar import OUTLIER_EVERY, SEMANTIC_KITTI_IDS

    root = street
    seen = set()
    for f in (0, 5):
        scan = read_velodyne(root / "sequences" / "00" / "velodyne" / f"{f:06d}.bin")
        raw = read_label_file(label_file(root, "00", f), len(scan))
        sem = semantic_ids(raw)
        seen |= set(sem.tolist())
        assert np.all(instance_ids(raw) > 0)  # the upper 16 bits carry instance ids
        assert np.all(sem[::OUTLIER_EVERY] == 1)
        train = train_ids(raw, "synth", table)
        keep = sem != 1
        # every mapped class is the class of the surface (the synth's trainIds)
        written = {k: v for k, v in SEMANTIC_KITTI_IDS.items()}
        for k, ids in written.items():
            for i in ids:
                assert table.lut[i] in (k, IGNORE)
        assert np.all((train[keep] == IGNORE) | np.isin(train[keep], table.scored_classes))
    # several ids per class, moving ids and unscored ids all occur on the street
    assert {40, 60} <= seen and {70, 71} <= seen and {10, 252} <= seen
    assert seen & {52, 99, 0, 1}


# ---- label-agreement -----------------------------------------------------------------------

@pytest.fixture(scope="module")
def street(tmp_path_factory):
    from vlrc_eval.protocols.synth import SynthConfig, SynthJob, run

    root = tmp_path_factory.mktemp("street")
    run(SynthJob(root, SynthConfig(frames=6, width=160, height=48, lidar_azimuth=256)))
    return root


def _noisy_labels(street: Path, out: Path) -> Path:
    """The GT label PNGs with a seeded 10 % of pixels replaced by another class or 255."""
    from vlrc_eval.io.labels import read_label_png, write_label_png

    rng = np.random.default_rng(0)
    for path in sorted((street / "labels" / "00").glob("*.png")):
        lab = read_label_png(path).copy()
        flip = rng.random(lab.shape) < 0.1
        lab[flip] = rng.choice(np.array([0, 2, 8, 10, 255], np.uint8), flip.sum())
        write_label_png(out / "00" / path.name, lab)
    return out


def _plain_agreement(street: Path, labels: Path, frames) -> tuple[np.ndarray, np.ndarray]:
    """A per-point loop: project each Velodyne point, read both labels."""
    import cv2

    from vlrc_eval.io.kitti import read_calib, read_velodyne

    calib = read_calib(street / "sequences" / "00" / "calib.txt")
    M = calib.projection("P2") @ calib.velo_to_cam0()
    text = TABLE_TEXT
    import tomllib

    table = {int(k): v["train_id"] for k, v in tomllib.loads(text)["ids"].items()}
    cm = np.zeros((19, 19), np.int64)
    abstain = np.zeros(19, np.int64)
    for f in frames:
        scan = read_velodyne(street / "sequences" / "00" / "velodyne" / f"{f:06d}.bin")
        raw = np.fromfile(street / "sequences" / "00" / "labels" / f"{f:06d}.label", "<u4")
        pseudo = cv2.imread(str(labels / "00" / f"{f:06d}.png"), cv2.IMREAD_UNCHANGED)
        H, W = pseudo.shape
        for x, r in zip(scan, raw):
            p = M @ np.array([x[0], x[1], x[2], 1.0], dtype=np.float64)
            if p[2] <= 0:
                continue
            u, v = round(p[0] / p[2]), round(p[1] / p[2])
            if not (0 <= u < W and 0 <= v < H):
                continue
            real = table[int(r) & 0xFFFF]
            if real == 255:
                continue
            if pseudo[v, u] == 255:
                abstain[real] += 1
            else:
                cm[real, pseudo[v, u]] += 1
    return cm, abstain


def test_label_agreement_equals_a_plain_computation(street, tmp_path):
    from vlrc_eval.protocols.label_agreement import (LabelAgreementConfig, LabelAgreementJob,
                                                     merge_results, run)

    labels = _noisy_labels(street, tmp_path / "noisy")
    job = LabelAgreementJob(kitti=street, lidar_labels=street, labels=labels,
                            cache=tmp_path / "cache")
    result = run(job)
    cm, abstain = _plain_agreement(street, labels, range(6))
    assert np.array_equal(np.asarray(result.state["confusion"]), cm)
    assert result.state["pseudo_ignore"] == abstain.tolist()
    assert cm.sum() > 1000 and abstain.sum() > 0
    # classes LiDAR cannot label are undefined, though the pseudo labels predict sky
    per = {c["name"]: c for c in result.per_class}
    assert cm[:, CLASSES.index("sky")].sum() > 0
    for name in ("sky", "wall", "traffic light", "bus", "train"):
        assert per[name]["iou"] is None and per[name]["acc"] is None
    tp = np.diag(cm)
    union = cm.sum(0) + cm.sum(1) - tp
    road = CLASSES.index("road")
    assert per["road"]["iou"] == pytest.approx(tp[road] / union[road])
    scored = [k for k in learning_map(TABLE_TEXT).scored_classes if union[k] > 0]
    assert result.metrics["miou"] == pytest.approx(np.mean([tp[k] / union[k] for k in scored]))
    assert result.metrics["overall_acc"] == pytest.approx(tp.sum() / cm.sum())
    # shards merge exactly
    shards = [run(LabelAgreementJob(kitti=street, lidar_labels=street, labels=labels,
                                    cache=tmp_path / "cache", shard=(i, 2))) for i in range(2)]
    merged = merge_results(shards)
    assert merged.state == {**result.state, "frames": merged.state["frames"]}
    assert merged.metrics == result.metrics
    with pytest.raises(IncompatibleStateError, match="disjoint shards"):
        merge_results([shards[0], shards[0]])


def test_label_agreement_cli_and_refusals(street, tmp_path, capsys):
    from vlrc_eval.cli.main import main
    from vlrc_eval.protocols.label_agreement import LabelAgreementConfig

    out = tmp_path / "agree.json"
    with pytest.raises(SystemExit) as exc:
        main(["label-agreement", "--kitti", str(street), "--lidar-labels", str(street),
              "--labels", str(street / "labels"), "--frames", "0:4", "--frame-stride", "2",
              "--cache", str(tmp_path / "c"), "-o", str(out), "-q"])
    assert exc.value.code == 0
    text = capsys.readouterr().out
    assert "label-agreement" in text and "road" in text
    result = json.loads(out.read_text())
    assert result["schema"] == "vlrc-eval/label-agreement"
    assert result["state"]["frames"] == {"00": [0, 2]}
    # the rendered GT labels agree with the surfaces the LiDAR hit but at class edges (a
    # rounded pixel of a 160 x 48 image can fall on the neighbouring surface)
    assert 0.9 < result["metrics"]["overall_acc"] < 1.0
    with pytest.raises(ConfigError, match="--frame-stride"):
        LabelAgreementConfig(frame_stride=0).validate()
    with pytest.raises(SystemExit) as exc:
        main(["label-agreement", "--kitti", str(street), "--lidar-labels", str(tmp_path),
              "--labels", str(street / "labels"), "-q"])
    assert exc.value.code == 1
    assert "SemanticKITTI label folders" in capsys.readouterr().err
    with pytest.raises(SystemExit) as exc:
        main(["label-agreement", "--kitti", str(street), "--lidar-labels", str(street), "-q"])
    assert exc.value.code == 1
    assert "--labels LABELS or --labeler" in capsys.readouterr().err
