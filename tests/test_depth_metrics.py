"""Depth metrics: golden hand-worked values, reference implementation for every preset,
merge equality, readers and bad inputs."""
from __future__ import annotations

import math

import cv2
import numpy as np
import pytest

from vlrc_eval.errors import ConfigError, FileFormatError, IncompatibleStateError, ShapeError
from vlrc_eval.io.depth_files import read_depth, write_dpt, write_pfm
from vlrc_eval.metrics import depth as dm
from vlrc_eval.protocols.depth import DepthConfig, DepthJob, merge_results, run
from vlrc_eval.protocols.common.presets import load_presets
from vlrc_eval.schema import Result

from _depth_data import make_frames, write_npy, write_png_gt
from _depth_reference import compute_errors, evaluate_image, evaluate_video

KEYS = dm.METRICS


def test_golden_hand_worked():
    # gt = [1, 2, 4], pred = [1, 2, 2]: one pixel off by half.
    sums = dm.error_sums(np.array([1.0, 2.0, 4.0]), np.array([1.0, 2.0, 2.0]))
    m = dm.metrics_from_sums(sums)
    assert m["abs_rel"] == pytest.approx(0.5 / 3)          # |4-2|/4 over 3 pixels
    assert m["sq_rel"] == pytest.approx(1.0 / 3)           # 4/4 over 3
    assert m["rmse"] == pytest.approx(math.sqrt(4.0 / 3))  # sqrt(4/3)
    assert m["rmse_log"] == pytest.approx(math.log(2) / math.sqrt(3))
    assert m["log10"] == pytest.approx(math.log10(2) / 3)
    # d = [0, 0, -log 2]: mean d^2 = log(2)^2/3, mean d = -log(2)/3
    assert m["silog"] == pytest.approx(math.sqrt(math.log(2) ** 2 / 3 - math.log(2) ** 2 / 9))
    assert m["delta1"] == pytest.approx(2 / 3)             # ratio 2 fails 1.25 and 1.5625
    assert m["delta2"] == pytest.approx(2 / 3)
    assert m["delta3"] == pytest.approx(2 / 3)             # ratio 2 > 1.25^3 = 1.953125
    m = dm.metrics_from_sums(dm.error_sums(np.array([4.0]), np.array([2.1])))
    assert m["delta3"] == 1.0                              # ratio 1.905 < 1.953125


def test_metrics_match_reference_formulas():
    rng = np.random.default_rng(0)
    gt = rng.uniform(1, 50, 1000)
    pred = gt * np.exp(0.2 * rng.standard_normal(1000))
    ours = dm.metrics_from_sums(dm.error_sums(gt, pred))
    ref = compute_errors(gt, pred)
    for k in KEYS:
        assert ours[k] == pytest.approx(ref[k], rel=1e-12), k


def test_empty_sums_are_undefined():
    assert all(v is None for v in dm.metrics_from_sums(dm.add_sums([])).values())


@pytest.mark.parametrize("crop", ["garg", "eigen", "none"])
def test_crop_matches_monodepth2_boxes(crop):
    from _depth_reference import crop_box

    h, w = 375, 1242
    box = crop_box(h, w, crop)
    mask = dm.crop_mask(h, w, crop)
    ref = np.zeros((h, w), bool)
    ref[box[0]:box[1], box[2]:box[3]] = True
    assert (mask == ref).all()


def _image_presets():
    return [name for name, p in load_presets("depth").items() if p["align_scope"] == "image"]


@pytest.mark.parametrize("preset", _image_presets())
def test_image_presets_match_reference(tmp_path, preset):
    settings = load_presets("depth")[preset]
    h, w = (480, 640) if preset == "nyu" else (60, 200)
    gts, preds = make_frames(n=3, h=h, w=w, seed=1)
    if preset == "nyu":
        gts = [g / 8.0 for g in gts]
        preds = [p / 8.0 for p in preds]
    write_npy(tmp_path / "gt", gts)
    # predictions at half resolution: the protocol resizes them bilinearly to the GT grid
    small = [cv2.resize(p, (w // 2, h // 2), interpolation=cv2.INTER_LINEAR) for p in preds]
    write_npy(tmp_path / "pred", small)
    result = run(DepthJob(tmp_path / "gt", tmp_path / "pred", DepthConfig.from_preset(preset)))
    rows = []
    for gt, p in zip(gts, small):
        up = cv2.resize(p, (w, h), interpolation=cv2.INTER_LINEAR).astype(np.float64)
        m, n = evaluate_image(gt.astype(np.float64), up, settings["min_depth"],
                              settings["max_depth"], settings["crop"], settings["align"])
        rows.append(m)
    for k in KEYS:
        assert result.metrics[k] == pytest.approx(np.mean([r[k] for r in rows]), rel=1e-9), k
    assert result.metrics["n_frames"] == 3


@pytest.mark.parametrize("preset", ["sintel", "bonn"])
def test_video_presets_match_reference(tmp_path, preset):
    settings = load_presets("depth")[preset]
    per_seq, weights = [], []
    for s in range(2):
        gts, preds = make_frames(n=3, h=40, w=96, seed=10 + s, sparse=0.9)
        write_npy(tmp_path / "gt" / f"seq{s}", gts)
        write_npy(tmp_path / "pred" / f"seq{s}", preds)
        m, n = evaluate_video([g.astype(np.float64) for g in gts],
                              [p.astype(np.float64) for p in preds],
                              settings["min_depth"], settings["max_depth"])
        per_seq.append(m)
        weights.append(n)
    result = run(DepthJob(tmp_path / "gt", tmp_path / "pred", DepthConfig.from_preset(preset)))
    assert set(result.per_sequence) == {"seq0", "seq1"}
    for k in KEYS:
        assert result.per_sequence["seq0"][k] == pytest.approx(per_seq[0][k], rel=1e-9), k
        ref = np.average([m[k] for m in per_seq], weights=weights)  # CUT3R: valid-pixel weights
        assert result.metrics[k] == pytest.approx(ref, rel=1e-9), k


def test_disparity_is_resized_before_inversion(tmp_path):
    gts, preds = make_frames(n=2, h=40, w=120, seed=2)
    disp = [cv2.resize(1.0 / p, (60, 20), interpolation=cv2.INTER_LINEAR) for p in preds]
    write_npy(tmp_path / "gt", gts)
    write_npy(tmp_path / "pred", disp)
    cfg = DepthConfig.from_preset("kitti", pred_is="disparity", crop="none")
    result = run(DepthJob(tmp_path / "gt", tmp_path / "pred", cfg))
    ref = [evaluate_image(g.astype(np.float64),
                          1.0 / cv2.resize(d, (120, 40)).astype(np.float64), 1e-3, 80, "none",
                          "median")[0] for g, d in zip(gts, disp)]
    assert result.metrics["abs_rel"] == pytest.approx(np.mean([r["abs_rel"] for r in ref]),
                                                      rel=1e-9)


def test_pixel_average_pools(tmp_path):
    gts, preds = make_frames(n=3, h=30, w=90, seed=3)
    write_npy(tmp_path / "gt", gts)
    write_npy(tmp_path / "pred", preds)
    cfg = DepthConfig.from_preset("metric", average="pixel")
    result = run(DepthJob(tmp_path / "gt", tmp_path / "pred", cfg))
    g = np.concatenate([x[(x > 1e-3) & (x < 80)] for x in gts]).astype(np.float64)
    p = np.concatenate([np.clip(y[(x > 1e-3) & (x < 80)], 1e-3, 80) for x, y in zip(gts, preds)])
    ref = compute_errors(g, p.astype(np.float64))
    assert result.metrics["rmse"] == pytest.approx(ref["rmse"], rel=1e-9)
    assert result.metrics["n_pixels"] == g.size


def test_shard_merge_equals_single_run(tmp_path):
    gts, preds = make_frames(n=7, seed=4)
    for s in ("a", "b"):
        write_npy(tmp_path / "gt" / s, gts)
        write_npy(tmp_path / "pred" / s, preds)
    cfg = DepthConfig.from_preset("kitti")
    single = run(DepthJob(tmp_path / "gt", tmp_path / "pred", cfg))
    shards = [run(DepthJob(tmp_path / "gt", tmp_path / "pred", cfg, shard=(i, 3)))
              for i in range(3)]
    for order in (shards, shards[::-1]):
        merged = merge_results([Result.from_dict(s.to_dict()) for s in order])
        assert merged.metrics == single.metrics
        assert merged.per_sequence == single.per_sequence
    with pytest.raises(IncompatibleStateError, match="frame .* twice"):
        merge_results([shards[0], shards[0]])


def test_merge_refuses_other_configuration(tmp_path):
    gts, preds = make_frames(n=2, seed=5)
    write_npy(tmp_path / "gt", gts)
    write_npy(tmp_path / "pred", preds)
    a = run(DepthJob(tmp_path / "gt", tmp_path / "pred", DepthConfig.from_preset("kitti")))
    b = run(DepthJob(tmp_path / "gt", tmp_path / "pred", DepthConfig.from_preset("metric")))
    with pytest.raises(IncompatibleStateError, match="different .*align"):
        merge_results([a, b])


def test_sequence_scope_merge_by_sequence(tmp_path):
    for s in range(3):
        gts, preds = make_frames(n=2, seed=20 + s, sparse=0.8)
        write_npy(tmp_path / "gt" / f"s{s}", gts)
        write_npy(tmp_path / "pred" / f"s{s}", preds)
    cfg = DepthConfig.from_preset("sintel")
    single = run(DepthJob(tmp_path / "gt", tmp_path / "pred", cfg))
    merged = merge_results([run(DepthJob(tmp_path / "gt", tmp_path / "pred", cfg, shard=(i, 2)))
                            for i in range(2)])
    assert merged.metrics == single.metrics


def test_png_reader_kitti_scale(tmp_path):
    depth = np.array([[0.0, 1.5], [80.0, 255.99]], np.float32)
    cv2.imwrite(str(tmp_path / "d.png"), np.round(depth * 256).astype(np.uint16))
    assert np.allclose(read_depth(tmp_path / "d.png", 256.0), np.round(depth * 256) / 256)


def test_dpt_and_pfm_round_trip(tmp_path):
    depth = np.random.default_rng(0).uniform(0, 10, (5, 7)).astype(np.float32)
    write_dpt(tmp_path / "a.dpt", depth)
    write_pfm(tmp_path / "a.pfm", depth)
    assert (read_depth(tmp_path / "a.dpt") == depth).all()
    assert (read_depth(tmp_path / "a.pfm") == depth).all()


def test_png_gt_folder_and_npz_prediction(tmp_path):
    gts, preds = make_frames(n=3, seed=6)
    write_png_gt(tmp_path / "gt", gts)
    np.savez(tmp_path / "pred.npz", depth=np.stack(preds))
    result = run(DepthJob(tmp_path / "gt", tmp_path / "pred.npz", DepthConfig.from_preset("kitti")))
    assert result.metrics["n_frames"] == 3
    assert result.inputs["matched_by"] == {"gt": "key"}


# --- bad inputs --------------------------------------------------------------------------

def test_missing_prediction_frame(tmp_path):
    gts, preds = make_frames(n=3, seed=7)
    write_npy(tmp_path / "gt", gts)
    write_npy(tmp_path / "pred", preds[:2])
    with pytest.raises(FileFormatError, match="GT frames without a prediction: 2"):
        run(DepthJob(tmp_path / "gt", tmp_path / "pred"))


def test_missing_path(tmp_path):
    with pytest.raises(FileFormatError, match="no such path"):
        run(DepthJob(tmp_path / "nope", tmp_path / "nope2"))


def test_shape_mismatch(tmp_path):
    write_npy(tmp_path / "gt", [np.ones((10, 10), np.float32)])
    write_npy(tmp_path / "pred", [np.ones((2, 10, 10), np.float32)])
    with pytest.raises(FileFormatError, match=r"expected a depth map of shape \(H, W\)"):
        run(DepthJob(tmp_path / "gt", tmp_path / "pred"))


def test_all_invalid_gt(tmp_path):
    write_npy(tmp_path / "gt", [np.zeros((10, 10), np.float32)])
    write_npy(tmp_path / "pred", [np.ones((10, 10), np.float32)])
    with pytest.raises(FileFormatError, match="no valid pixel in any frame"):
        run(DepthJob(tmp_path / "gt", tmp_path / "pred"))


def test_nan_prediction(tmp_path):
    pred = np.ones((10, 10), np.float32)
    pred[3, 3] = np.nan
    write_npy(tmp_path / "gt", [np.full((10, 10), 5.0, np.float32)])
    write_npy(tmp_path / "pred", [pred])
    with pytest.raises(ShapeError, match="1 NaN value"):
        run(DepthJob(tmp_path / "gt", tmp_path / "pred"))


def test_unreadable_png(tmp_path):
    (tmp_path / "gt").mkdir()
    (tmp_path / "gt" / "000000.png").write_bytes(b"not a png at all")
    write_npy(tmp_path / "pred", [np.ones((10, 10), np.float32)])
    with pytest.raises(FileFormatError, match="OpenCV cannot decode"):
        run(DepthJob(tmp_path / "gt", tmp_path / "pred"))


def test_eight_bit_png_is_refused(tmp_path):
    (tmp_path / "gt").mkdir()
    cv2.imwrite(str(tmp_path / "gt" / "000000.png"), np.ones((4, 4), np.uint8))
    write_npy(tmp_path / "pred", [np.ones((4, 4), np.float32)])
    with pytest.raises(FileFormatError, match="16-bit single-channel"):
        run(DepthJob(tmp_path / "gt", tmp_path / "pred"))


def test_unknown_preset():
    with pytest.raises(ConfigError, match="--preset nope: expected one of .*kitti"):
        DepthConfig.from_preset("nope")


def test_bad_depth_range():
    with pytest.raises(ConfigError, match="0 <= min < max"):
        DepthConfig.from_preset("kitti", min_depth=5.0, max_depth=1.0)


def test_truncated_dpt(tmp_path):
    write_dpt(tmp_path / "a.dpt", np.ones((4, 4), np.float32))
    (tmp_path / "a.dpt").write_bytes((tmp_path / "a.dpt").read_bytes()[:-4])
    with pytest.raises(FileFormatError, match="truncated"):
        read_depth(tmp_path / "a.dpt")


def test_missing_sequence(tmp_path):
    gts, preds = make_frames(n=1, seed=8)
    write_npy(tmp_path / "gt" / "s1", gts)
    write_npy(tmp_path / "gt" / "s2", gts)
    write_npy(tmp_path / "pred" / "s1", preds)
    write_npy(tmp_path / "pred" / "s3", preds)
    with pytest.raises(FileFormatError, match="a prediction for every ground-truth sequence.*none for s2"):
        run(DepthJob(tmp_path / "gt", tmp_path / "pred"))
