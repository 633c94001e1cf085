"""The preprocessing geometry of the converters (io/converters/preprocess.py).

Checked independently: an image whose pixels hold their own coordinates is put through each
model's resize + crop/pad (restated here from the models' loaders with OpenCV's half-pixel
resize and plain slicing/padding); the coordinates that land on the grid must be where
``original_to_grid`` says. Then a plane rendered on the grid with the grid's K must come back
at the original resolution as the plane rendered there with the original K.
"""
from __future__ import annotations

import cv2
import numpy as np
import pytest

from vlrc_eval.errors import ConfigError, ConventionError
from vlrc_eval.io.converters.preprocess import (Preprocess, depth_to_original,
                                                preprocess_for)

SIZES = [(1242, 375), (640, 480), (480, 640), (512, 512), (1024, 436), (300, 300)]


def coordinate_image(W0, H0):
    u, v = np.meshgrid(np.arange(W0, dtype=np.float32), np.arange(H0, dtype=np.float32))
    return np.dstack([u, v, np.zeros_like(u)])


def model_preprocess(image, recipe):
    """Plain restatement of the loaders (VGGT load_fn.py, DUSt3R utils/image.py)."""
    H0, W0 = image.shape[:2]
    if recipe in ("vggt-crop", "vggt-pad"):
        if recipe == "vggt-crop" or W0 >= H0:
            nw, nh = 518, round(H0 * (518 / W0) / 14) * 14
        else:
            nw, nh = round(W0 * (518 / H0) / 14) * 14, 518
        img = cv2.resize(image, (nw, nh), interpolation=cv2.INTER_LINEAR)
        if recipe == "vggt-crop":
            if nh > 518:
                start = (nh - 518) // 2
                img = img[start:start + 518]
            return img
        top, left = (518 - nh) // 2, (518 - nw) // 2
        out = np.full((518, 518, 3), np.nan, np.float32)
        out[top:top + nh, left:left + nw] = img
        return out
    if recipe == "dust3r-512":
        S = max(W0, H0)
        nw, nh = int(round(W0 * 512 / S)), int(round(H0 * 512 / S))
        img = cv2.resize(image, (nw, nh), interpolation=cv2.INTER_LINEAR)
        cx, cy = nw // 2, nh // 2
        hw, hh = ((2 * cx) // 16) * 8, ((2 * cy) // 16) * 8
        if nw == nh:
            hh = 3 * hw // 4
        return img[cy - hh:cy + hh, cx - hw:cx + hw]
    if recipe == "dust3r-224":
        long_edge = round(224 * max(W0 / H0, H0 / W0))
        S = max(W0, H0)
        nw, nh = int(round(W0 * long_edge / S)), int(round(H0 * long_edge / S))
        img = cv2.resize(image, (nw, nh), interpolation=cv2.INTER_LINEAR)
        cx, cy = nw // 2, nh // 2
        half = min(cx, cy)
        return img[cy - half:cy + half, cx - half:cx + half]
    raise AssertionError(recipe)


@pytest.mark.parametrize("recipe", ["vggt-crop", "vggt-pad", "dust3r-512", "dust3r-224"])
@pytest.mark.parametrize("size", SIZES, ids=lambda s: f"{s[0]}x{s[1]}")
def test_grid_geometry_against_the_loaders(recipe, size):
    W0, H0 = size
    grid_img = model_preprocess(coordinate_image(W0, H0), recipe)
    Hg, Wg = grid_img.shape[:2]
    pre = preprocess_for(recipe, (W0, H0), (Wg, Hg))
    assert pre.grid_size == (Wg, Hg)
    # interior grid pixels (away from the resize's clamped border and from padding)
    u0, v0 = grid_img[..., 0], grid_img[..., 1]
    ok = np.isfinite(u0) & (u0 > 2) & (u0 < W0 - 3) & (v0 > 2) & (v0 < H0 - 3)
    ug, vg = pre.original_to_grid(u0[ok], v0[ok])
    gy, gx = np.nonzero(ok)
    assert np.abs(ug - gx).max() < 1e-3 and np.abs(vg - gy).max() < 1e-3


def test_meta_and_known_values():
    pre = preprocess_for("vggt-crop", (1242, 906), (518, 378))
    assert pre.meta() == {"crop": [0.0, 0.0, 1242.0, 906.0], "resize": [518, 378]}
    tall = preprocess_for("vggt-crop", (480, 640))  # 518 x 686 resized, 518 rows kept
    assert tall.grid_size == (518, 518)
    assert tall.crop[1] == pytest.approx(84 * 640 / 686) and tall.crop[3] == pytest.approx(
        518 * 640 / 686)
    pad = preprocess_for("vggt-pad", (1242, 375))  # 518 x 154 inside 518 x 518
    assert pad.grid_size == (518, 518) and pad.crop[1] < 0 and pad.crop[0] == 0
    kitti = preprocess_for("dust3r-512", (1242, 375))
    assert kitti.grid_size == (512, 144)


def pinhole(f, cx, cy):
    return np.array([[f, 0, cx], [0, f * 1.01, cy], [0, 0, 1.0]])


def plane_depth(K, W, H, n=np.array([0.1, -0.2, -1.0]), d=-5.0):
    """z-depth of the plane n.X = d seen through K on a W x H grid (pixel centres at ints)."""
    u, v = np.meshgrid(np.arange(W, dtype=np.float64), np.arange(H, dtype=np.float64))
    rays = np.stack([(u - K[0, 2]) / K[0, 0], (v - K[1, 2]) / K[1, 1], np.ones_like(u)], -1)
    z = d / (rays @ n)
    return np.where(z > 0, z, 0.0)


@pytest.mark.parametrize("recipe, size", [("vggt-crop", (640, 480)), ("vggt-crop", (480, 640)),
                                          ("vggt-pad", (1242, 375)), ("dust3r-512", (1242, 375)),
                                          ("dust3r-224", (640, 480))])
def test_depth_and_K_back_to_the_original(recipe, size):
    W0, H0 = size
    K0 = pinhole(0.8 * W0, W0 / 2 - 3.5, H0 / 2 + 2.0)
    pre = preprocess_for(recipe, (W0, H0))
    sx, sy = pre.scale()
    # K on the grid, from the docs/design.md section 1 mapping written out plainly
    Kg = K0.copy()
    Kg[0, 0], Kg[1, 1] = K0[0, 0] * sx, K0[1, 1] * sy
    Kg[0, 2] = (K0[0, 2] - pre.crop[0] + 0.5) * sx - 0.5
    Kg[1, 2] = (K0[1, 2] - pre.crop[1] + 0.5) * sy - 0.5
    assert np.allclose(pre.intrinsics_to_original(Kg), K0, atol=1e-9)
    grid_depth = plane_depth(Kg, *pre.grid_size).astype(np.float32)
    back = depth_to_original(grid_depth, pre)
    truth = plane_depth(K0, W0, H0)
    ug, vg = pre.original_to_grid(np.arange(W0), np.arange(H0))
    seen = ((vg[:, None] >= 0) & (vg[:, None] <= pre.grid_size[1] - 1)
            & (ug[None, :] >= 0) & (ug[None, :] <= pre.grid_size[0] - 1) & (truth > 0))
    # bilinear on a smooth plane; OpenCV's remap quantises coordinates to 1/32 px
    rel = np.abs(back[seen] - truth[seen]) / truth[seen]
    assert seen.mean() > 0.3 and np.percentile(rel, 99) < 2e-3
    outside = ((vg[:, None] < -0.5) | (vg[:, None] > pre.grid_size[1] - 0.5)
               | (ug[None, :] < -0.5) | (ug[None, :] > pre.grid_size[0] - 0.5))
    assert np.all(back[outside] == 0)
    if recipe == "vggt-crop" and H0 > W0:
        assert outside.any()  # the cut rows


def test_invalid_depth_does_not_bleed():
    pre = Preprocess((8, 8), (0.0, 0.0, 8.0, 8.0), (4, 4), "none")
    grid = np.full((4, 4), 5.0, np.float32)
    grid[1, 1] = 0.0
    grid[2, 2] = np.nan
    back = depth_to_original(grid, pre)
    assert np.all((back == 0) | (back == 5.0))
    # original pixels that interpolate from a bad grid pixel are invalid; the rest are 5
    assert (back == 0).sum() >= 2 and (back == 5.0).sum() > 30
    assert back[0, 7] == 5.0 and back[2, 2] == 0.0


def test_errors():
    with pytest.raises(ConventionError, match="expected a 512x144 grid.*found depth maps of "
                                              "512x384"):
        preprocess_for("dust3r-512", (1242, 375), (512, 384))
    with pytest.raises(ConfigError, match="one of vggt-crop"):
        preprocess_for("resize-ish", (10, 10))
    with pytest.raises(ConfigError, match="both positive"):
        preprocess_for("vggt-crop", (0, 10))
    with pytest.raises(ConfigError, match="grid size"):
        preprocess_for("none", (10, 10))
