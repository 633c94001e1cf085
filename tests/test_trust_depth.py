"""``depth`` never gives a silently wrong number (issue "never a silently wrong number",
situations 2, 5, 6 and 8): a dump's meta.json crop is honoured, PNG depth needs a stated scale,
an npz member must be named, ``--preset none`` compares as given, a non-finite metric is an
error and a merge of broken shards is refused without a traceback."""
from __future__ import annotations

import json

import numpy as np
import pytest

from _street import copy, depth_stack, make_street, ok, refused


@pytest.fixture(scope="module")
def street(tmp_path_factory):
    return make_street(tmp_path_factory.mktemp("street") / "A", seed=0)


def _crop_dump(street, d, crop, resize=None):
    """The GT depth cut at ``crop`` (x0, y0, w, h) (and resized) as a dump with meta.json."""
    import cv2

    depth, poses, K = depth_stack(street / "gt" / "00")
    x0, y0, w, h = crop
    out = d / "00"
    (out / "depth").mkdir(parents=True)
    for i, full in enumerate(depth):
        grid = full[y0:y0 + h, x0:x0 + w]
        if resize is not None:
            grid = cv2.resize(grid, tuple(resize), interpolation=cv2.INTER_NEAREST)
        np.save(out / "depth" / f"{i:06d}.npy", grid)
    (out / "meta.json").write_text(json.dumps({"crop": list(crop),
                                               "resize": list(resize or (w, h))}))
    return out


def test_an_exact_prediction_over_a_crop_scores_zero(street, tmp_path, capsys):
    # situation 2: the grid was stretched over the whole GT image (abs_rel 0.32 before)
    pred = _crop_dump(street, tmp_path, (20, 10, 120, 30))
    for preset in ("kitti", "none"):
        r = ok(["depth", "--gt", street / "gt" / "00", "--pred", pred, "--preset", preset],
               capsys)
        assert r["metrics"]["abs_rel"] < 1e-7 and r["metrics"]["delta1"] == 1.0
    # only the pixels inside the crop are scored: 120 x 30 per frame, all GT > 0 there
    gt = depth_stack(street / "gt" / "00")[0]
    inside = gt[:, 10:40, 20:140]
    r = ok(["depth", "--gt", street / "gt" / "00", "--pred", pred, "--preset", "none"], capsys)
    assert r["metrics"]["n_pixels"] == int((inside > 0).sum())


def test_a_crop_of_a_resized_grid_matches_kitti_seg_mapping(street, tmp_path, capsys):
    """The same mapping as kitti-seg (GridMap with the crop): a 2x nearest-downsampled crop
    read back at the GT pixels is the plain numpy reference of section 1's rule."""
    from vlrc_eval.geometry.pinhole import GridMap, bilinear_sample

    pred = _crop_dump(street, tmp_path, (0, 8, 160, 32), resize=(80, 16))
    r = ok(["depth", "--gt", street / "gt" / "00", "--pred", pred, "--preset", "none",
            "--min-depth", "1e-3"], capsys)
    gt = depth_stack(street / "gt" / "00")[0]
    H, W = gt.shape[1:]
    rows = []
    for i in range(len(gt)):
        grid = np.load(pred / "depth" / f"{i:06d}.npy")
        m = GridMap.between((H, W), grid.shape, (0, 8, 160, 32))
        v, u = np.mgrid[0:H, 0:W]
        xm, ym = m.to_map(u.ravel().astype(float), v.ravel().astype(float))
        inside = (ym >= -0.5) & (ym <= grid.shape[0] - 0.5)
        p = np.maximum(bilinear_sample(grid, xm, ym), 1e-3)
        g = gt[i].ravel().astype(np.float64)
        keep = inside & (g > 1e-3)
        rows.append(np.mean(np.abs(g[keep] - p[keep]) / g[keep]))
    assert r["metrics"]["abs_rel"] == pytest.approx(np.mean(rows), rel=1e-9)


def test_png_depth_in_a_dump_uses_its_stated_scale(street, tmp_path, capsys):
    import cv2

    depth = depth_stack(street / "gt" / "00")[0]
    pred = tmp_path / "png" / "00"
    (pred / "depth").mkdir(parents=True)
    for i, d in enumerate(depth):
        cv2.imwrite(str(pred / "depth" / f"{i:06d}.png"),
                    np.round(d * 256).astype(np.uint16))
    line = refused(["depth", "--gt", street / "gt" / "00", "--pred", pred, "--preset", "none"],
                   capsys, "000000.png", "PNG depth scale", "depth_scale")
    assert "meta.json" in line
    (pred / "meta.json").write_text('{"depth_scale": 256}')
    r = ok(["depth", "--gt", street / "gt" / "00", "--pred", pred, "--preset", "none"], capsys)
    assert r["metrics"]["abs_rel"] < 1e-3  # the 1/256 m rounding of the PNG
    refused(["depth", "--gt", street / "gt" / "00", "--pred", pred, "--preset", "none",
             "--pred-png-scale", "1000"], capsys, "depth_scale 256", "drop --pred-png-scale")


def test_plain_png_files_need_a_scale(street, tmp_path, capsys):
    import cv2

    depth = depth_stack(street / "gt" / "00")[0]
    gt = tmp_path / "gtpng"
    gt.mkdir()
    for i, d in enumerate(depth):
        cv2.imwrite(str(gt / f"{i:06d}.png"), np.round(d * 256).astype(np.uint16))
    refused(["depth", "--gt", gt, "--pred", street / "gt" / "00", "--preset", "none"],
            capsys, "000000.png", "--gt-png-scale")
    r = ok(["depth", "--gt", gt, "--pred", street / "gt" / "00", "--preset", "none",
            "--gt-png-scale", "256"], capsys)
    assert r["metrics"]["abs_rel"] < 1e-2


def test_an_npz_member_must_be_named_depth(street, tmp_path, capsys):
    depth = depth_stack(street / "gt" / "00")[0]
    pred = tmp_path / "npz"
    pred.mkdir()
    for i, d in enumerate(depth):
        np.savez(pred / f"{i:06d}.npz", disparity=1.0 / np.maximum(d, 1e-3))
    refused(["depth", "--gt", street / "gt" / "00", "--pred", pred, "--preset", "none"],
            capsys, "000000.npz", "'depth'", "disparity")


def test_preset_none_compares_as_given(street, tmp_path, capsys):
    # situation 6: preset none applied the KITTI protocol (crop, median scaling, 1e-3..80 m)
    depth, poses, K = depth_stack(street / "gt" / "00")
    pred = tmp_path / "twice.npz"
    np.savez(pred, depth=2 * depth)
    r = ok(["depth", "--gt", street / "gt" / "00", "--pred", pred, "--preset", "none"], capsys)
    assert r["metrics"]["abs_rel"] == pytest.approx(1.0, abs=1e-12)  # no alignment
    assert r["metrics"]["n_pixels"] == int((depth > 0).sum())  # no crop, no cap
    assert r["config"]["align"] == "none" and r["config"]["crop"] == "none"
    assert r["config"]["min_depth"] == 0.0 and r["config"]["max_depth"] is None
    kitti = ok(["depth", "--gt", street / "gt" / "00", "--pred", pred], capsys)
    assert kitti["metrics"]["abs_rel"] < 1e-9  # median scaling undoes the factor 2


def test_non_finite_metrics_are_errors(street, tmp_path, capsys):
    # situation 5: zero predictions with --min-depth 0 wrote null log errors, exit 0
    depth = depth_stack(street / "gt" / "00")[0]
    pred = tmp_path / "zeros.npz"
    np.savez(pred, depth=np.zeros_like(depth))
    refused(["depth", "--gt", street / "gt" / "00", "--pred", pred, "--preset", "metric",
             "--min-depth", "0"], capsys, "zeros.npz (frame 0)", "non-finite",
            "--min-depth > 0")
    r = ok(["depth", "--gt", street / "gt" / "00", "--pred", pred, "--preset", "metric"],
           capsys)
    assert all(v is not None for k, v in r["metrics"].items())  # clipped to 1e-3: finite


def test_merge_of_shards_with_nulls_is_refused(street, tmp_path, capsys):
    """Shards written by an older version (null sums where a NaN was) are refused with one
    line, never a traceback."""
    pred = tmp_path / "p.npz"
    np.savez(pred, depth=depth_stack(street / "gt" / "00")[0] * 1.1)
    paths = []
    for i in range(2):
        path = tmp_path / f"s{i}.json"
        ok(["depth", "--gt", street / "gt" / "00", "--pred", pred, "--shard", f"{i}/2",
            "-o", path], capsys)
        data = json.loads(path.read_text())
        frames = data["state"]["sequences"]["00"]["frames"]
        next(iter(frames.values()))["log_sq"] = None
        path.write_text(json.dumps(data))
        paths.append(path)
    refused(["merge", *paths], capsys, "s0.json", "null", "log_sq")
