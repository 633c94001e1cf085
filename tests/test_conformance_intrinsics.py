"""Conformance matrix, intrinsics rows (docs/conformance.md): every K source against the
street's calib.txt P2 gives AFE = 0 px: a dump, text and .npy K, calib.txt P2 itself, VGGT at
model resolution, and the DUSt3R / MASt3R / MonST3R / CUT3R grids that were resized *and
cropped* (through convert in both resolutions, and as a bare K with --preprocess).
"""
from __future__ import annotations

import cv2
import numpy as np
import pytest

from _conformance import gt_arrays, model_files, ok, refused, street

ZERO = 1e-9
W0, H0 = 320, 96
# the loaders' grids for a 320x96 image, derived by hand from docs/convert.md's recipes:
# dust3r-512: long side to 512 -> 512x154 (round(153.6)); centred crop to half sizes
#   ((2 * c) // 16) * 8: rows 77 - 72 .. 77 + 72 = 5 .. 149 -> 512x144
# vggt-crop: width 518, height round(96 * 518 / 320 / 14) * 14 = 154, nothing cut -> 518x154
GRIDS = {"dust3r-512": ((512, 144), (512 / 320, 154 / 96), (0.0, 5.0)),
         "vggt-crop": ((518, 154), (518 / 320, 154 / 96), (0.0, 0.0))}


def grid_K(K, recipe):
    """K of the model's grid: resize by (sx, sy), then cut (x1, y1) resized pixels off, with
    pixel centres at integers (docs/design.md section 1): c' = (c + 0.5) s - 0.5 - cut."""
    _, (sx, sy), (x1, y1) = GRIDS[recipe]
    Kg = K.copy()
    Kg[0, 0], Kg[1, 1] = K[0, 0] * sx, K[1, 1] * sy
    Kg[0, 2] = (K[0, 2] + 0.5) * sx - 0.5 - x1
    Kg[1, 2] = (K[1, 2] + 0.5) * sy - 0.5 - y1
    return Kg


@pytest.fixture(scope="module")
def root(tmp_path_factory):
    return street(tmp_path_factory)


@pytest.fixture(scope="module")
def forms(root, tmp_path_factory):
    """form -> (pred path, options)."""
    from vlrc_eval.cli.main import main

    out = tmp_path_factory.mktemp("intrinsics_forms")
    depth, T, K = gt_arrays(root)
    f = {"dump-folder": (root / "gt" / "00", []),
         "calib-P2": (root / "sequences" / "00" / "calib.txt", [])}
    np.savez(out / "00.npz", depth=depth, poses=T, intrinsics=K)
    f["dump-npz"] = (out / "00.npz", [])
    (out / "fxfycxcy.txt").write_text(" ".join(f"{v:.17g}" for v in
                                               (K[0, 0], K[1, 1], K[0, 2], K[1, 2])) + "\n")
    f["text"] = (out / "fxfycxcy.txt", ["--pred-size", f"{W0}x{H0}"])
    np.save(out / "K.npy", K)
    f["npy"] = (out / "K.npy", ["--pred-size", f"{W0}x{H0}"])
    for fmt, recipe in (("vggt", "vggt-crop"), ("dust3r", "dust3r-512"),
                        ("mast3r", "dust3r-512"), ("monst3r", "dust3r-512"),
                        ("cut3r", "dust3r-512")):
        (gw, gh), *_ = GRIDS[recipe]
        Kg = grid_K(K, recipe)
        grid_depth = np.stack([cv2.resize(d, (gw, gh), interpolation=cv2.INTER_NEAREST)
                               for d in depth])
        src = model_files(fmt, out / "raw" / fmt, grid_depth, T, Kg)
        for resolution in ("model", "original"):
            dump = out / f"{fmt}-{resolution}" / "00"
            with pytest.raises(SystemExit) as exc:
                main(["convert", "--from", fmt, str(src), str(dump), "--image-size",
                      f"{W0}x{H0}", "--resolution", resolution, "-q"])
            assert exc.value.code == 0
            f[f"convert-{fmt}-{resolution}"] = (dump, [])
        np.save(out / f"{fmt}_grid_K.npy", Kg)
        f[f"{fmt}-grid-K"] = (out / f"{fmt}_grid_K.npy", ["--pred-size", f"{gw}x{gh}",
                                                          "--preprocess", recipe])
    return f


FORMS = ["dump-folder", "calib-P2", "dump-npz", "text", "npy",
         *[f"convert-{fmt}-{res}" for fmt in ("vggt", "dust3r", "mast3r", "monst3r", "cut3r")
           for res in ("model", "original")],
         *[f"{fmt}-grid-K" for fmt in ("vggt", "dust3r", "mast3r", "monst3r", "cut3r")]]


@pytest.mark.parametrize("form", FORMS)
def test_exact_K_scores_zero(root, forms, form, capsys):
    pred, extra = forms[form]
    r = ok(["intrinsics", "--gt", root / "sequences" / "00" / "calib.txt", "--pred", pred,
            *extra], capsys)
    m = r["metrics"]
    assert m["afe_px"] <= ZERO and m["afe_fx_px"] <= ZERO and m["afe_fy_px"] <= ZERO, \
        (form, m)


def test_defect3_cropped_grid_without_preprocess_is_refused(root, forms, capsys):
    """A DUSt3R-family K of the 512x144 grid (320x96 resized to 512x154 and cropped):
    --pred-size alone scaled x and y by different factors (AFE fy 12.75 px before); now the
    aspect mismatch (6.7 % > 3 %) is refused with the fix."""
    pred, _ = forms["dust3r-grid-K"]
    refused(["intrinsics", "--gt", root / "sequences" / "00" / "calib.txt", "--pred", pred,
             "--pred-size", "512x144"], capsys, "--preprocess dust3r-512")
    from vlrc_eval.errors import ConfigError, ConventionError
    from vlrc_eval.protocols.intrinsics import job_from_options, run

    with pytest.raises(ConfigError, match="aspect"):
        run(job_from_options(gt=root / "sequences" / "00" / "calib.txt", pred=pred,
                             pred_size="512x144"))
    with pytest.raises(ConventionError, match="512x144"):  # the wrong recipe for the grid
        run(job_from_options(gt=root / "sequences" / "00" / "calib.txt", pred=pred,
                             pred_size="512x144", preprocess="dust3r-224"))
    with pytest.raises(ConfigError, match="meta.json"):  # a dump states its own crop
        run(job_from_options(gt=root / "sequences" / "00" / "calib.txt",
                             pred=forms["convert-dust3r-model"][0], preprocess="dust3r-512"))


def test_stretched_grid_stated_as_none_scales_each_axis(root, tmp_path, capsys):
    """--preprocess none: the grid is the whole image stretched; a K of that grid scores 0."""
    K = gt_arrays(root)[2]
    sx, sy = 512 / W0, 144 / H0
    Kg = K.copy()
    Kg[0, 0], Kg[1, 1] = K[0, 0] * sx, K[1, 1] * sy
    Kg[0, 2], Kg[1, 2] = (K[0, 2] + 0.5) * sx - 0.5, (K[1, 2] + 0.5) * sy - 0.5
    np.save(tmp_path / "K.npy", Kg)
    m = ok(["intrinsics", "--gt", root / "sequences" / "00" / "calib.txt", "--pred",
            tmp_path / "K.npy", "--pred-size", "512x144", "--preprocess", "none"],
           capsys)["metrics"]
    assert m["afe_px"] <= ZERO


def test_sintel_cam_ground_truth(root, tmp_path, capsys):
    """A Sintel .cam (tag 202021.25, M 3x3 and N 3x4 float64) holding the street's K as the
    ground truth, the same K as text for Sintel's 1024x436 images: AFE 0."""
    import struct

    K = gt_arrays(root)[2]
    cams = tmp_path / "cam" / "00"
    cams.mkdir(parents=True)
    for i in range(3):
        (cams / f"frame_{i + 1:04d}.cam").write_bytes(
            struct.pack("<f", 202021.25) + K.astype("<f8").tobytes()
            + np.hstack([np.eye(3), np.zeros((3, 1))]).astype("<f8").tobytes())
    (tmp_path / "K.txt").write_text(" ".join(f"{v:.17g}" for v in
                                             (K[0, 0], K[1, 1], K[0, 2], K[1, 2])) + "\n")
    m = ok(["intrinsics", "--gt", cams, "--pred", tmp_path / "K.txt", "--pred-size",
            "1024x436"], capsys)["metrics"]
    assert m["afe_px"] <= ZERO and m["n_frames"] == 3


def test_known_focal_error(root, tmp_path, capsys):
    """fx off by +3 px and fy by -2 px: AFE fx 3, fy 2, mean 2.5 exactly."""
    K = gt_arrays(root)[2]
    (tmp_path / "K.txt").write_text(f"{K[0, 0] + 3:.17g} {K[1, 1] - 2:.17g} {K[0, 2]:.17g} "
                                    f"{K[1, 2]:.17g}\n")
    m = ok(["intrinsics", "--gt", root / "sequences" / "00" / "calib.txt", "--pred",
            tmp_path / "K.txt", "--pred-size", f"{W0}x{H0}"], capsys)["metrics"]
    assert m["afe_fx_px"] == pytest.approx(3, abs=1e-9)
    assert m["afe_fy_px"] == pytest.approx(2, abs=1e-9)
    assert m["afe_px"] == pytest.approx(2.5, abs=1e-9)
