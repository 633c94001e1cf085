"""CO3D-style extrinsics (PyTorch3D R / T per frame) read as camera-to-world OpenCV poses:
against VGGT's convert_pt3d_RT_to_opencv transcribed here, exact prediction -> perfect score
in ``pose --auc`` from .npz and .json, and one-line errors."""
from __future__ import annotations

import json

import numpy as np
import pytest

from test_alignment import random_trajectory
from test_pose_cli import cli
from vlrc_eval.errors import FileFormatError, ShapeError
from vlrc_eval.io.co3d import (T_world_cam_to_pytorch3d, pytorch3d_to_T_world_cam,
                               read_co3d_extrinsics)
from vlrc_eval.io.trajectories import detect_trajectory_format


def vggt_convert(R, T):
    """VGGT test_co3d.py convert_pt3d_RT_to_opencv, then the inverse of the w2c extrinsic."""
    rot, trans = np.array(R, dtype=float), np.array(T, dtype=float)
    trans[:2] *= -1
    rot[:, :2] *= -1
    rot = rot.transpose(1, 0)
    E = np.eye(4)
    E[:3, :3], E[:3, 3] = rot, trans
    return np.linalg.inv(E)


def test_convention_matches_vggt_and_round_trips():
    rng = np.random.default_rng(0)
    T_wc = random_trajectory(rng, 12)
    R, T = T_world_cam_to_pytorch3d(T_wc)
    back = pytorch3d_to_T_world_cam(R, T)
    np.testing.assert_allclose(back, T_wc, atol=1e-12)
    for i in range(12):
        np.testing.assert_allclose(back[i], vggt_convert(R[i], T[i]), atol=1e-12)
    # PyTorch3D's row-vector form: X_cam = X_world @ R + T, +X left, +Y up
    X = rng.normal(size=3)
    x_cam_cv = np.linalg.inv(T_wc[0]) @ np.append(X, 1.0)
    x_cam_p3d = X @ R[0] + T[0]
    np.testing.assert_allclose(x_cam_p3d, x_cam_cv[:3] * [-1, -1, 1], atol=1e-12)


@pytest.mark.parametrize("form", ["npz", "json", "json-records"])
def test_exact_prediction_scores_perfectly(tmp_path, capsys, form):
    rng = np.random.default_rng(1)
    T_wc = random_trajectory(rng, 15)
    R, T = T_world_cam_to_pytorch3d(T_wc)
    if form == "npz":
        gt = tmp_path / "seq.npz"
        np.savez(gt, R=R, T=T, frames=np.arange(15))
    elif form == "json":
        gt = tmp_path / "seq.json"
        gt.write_text(json.dumps({"R": R.tolist(), "T": T.tolist()}))
    else:
        gt = tmp_path / "seq.json"
        gt.write_text(json.dumps([{"R": r.tolist(), "T": t.tolist(), "frame": i,
                                   "filepath": f"img{i}.jpg"} for i, (r, t) in
                                  enumerate(zip(R, T))]))
    assert detect_trajectory_format(gt) == "co3d"
    poses, frames = read_co3d_extrinsics(gt)
    np.testing.assert_allclose(poses, T_wc, atol=1e-12)
    np.save(tmp_path / "pred.npy", T_wc)
    code, out, err = cli(capsys, "pose", "--gt", gt, "--pred", tmp_path / "pred.npy", "--auc",
                         "--format", "json")
    assert code == 0, err
    m = json.loads(out)["metrics"]
    assert m["auc_30"] == 1.0 and m["auc_3"] == 1.0 and m["ate_rmse"] < 1e-9


def test_errors(tmp_path, capsys):
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"R": [[1, 0, 0]], "T": [[0, 0, 0]]}))
    with pytest.raises(ShapeError, match=r"R \(N, 3, 3\) and T \(N, 3\)"):
        read_co3d_extrinsics(bad)
    bad.write_text(json.dumps({"rotation": []}))
    with pytest.raises(FileFormatError, match="CO3D-style extrinsics"):
        read_co3d_extrinsics(bad)
    np.save(tmp_path / "p.npy", np.tile(np.eye(4), (3, 1, 1)))
    code, _, err = cli(capsys, "pose", "--gt", bad, "--pred", tmp_path / "p.npy")
    assert code == 1 and err.count("\n") == 1 and "CO3D-style" in err
