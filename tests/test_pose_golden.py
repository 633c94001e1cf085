"""Golden tests of ``vlrc-eval pose`` on real trajectories (../shared/fixtures).

Reference numbers come from three places, each agreeing to a relative 1e-6 for every metric:
1. evo's Python API (evo 1.38, a test-only dependency) called here on the same files;
2. the evo command line: the values in EVO_CLI were produced by the command next to each
   (run in ../shared/fixtures, with ``--save_results X.zip`` to read full-precision
   ``stats.json``; evo 1.38.1, numpy 2.4, scipy 1.17);
3. for KITTI t_err / r_err: ``kitti_odom_eval_reference`` below, a plain re-implementation of
   Huangying-Zhan/kitti-odom-eval ``kitti_odometry.py`` (``KittiEvalOdom.eval``; the package is
   not on PyPI and could not be run), read with the search tool and rewritten loop by loop,
   including its re-expression of both trajectories in the first predicted frame and its
   general-matrix inverses.
Tests skip when ../shared is absent.
"""
from __future__ import annotations

import copy
import json
from pathlib import Path

import numpy as np
import pytest

from vlrc_eval.protocols.pose import PoseConfig, PoseJob, run

evo_metrics = pytest.importorskip("evo.core.metrics")
from evo.core import sync  # noqa: E402
from evo.core.metrics import PoseRelation, Unit  # noqa: E402
from evo.core.trajectory import PosePath3D  # noqa: E402
from evo.tools import file_interface  # noqa: E402

STATS = ("rmse", "mean", "median", "std", "min", "max")
REL = 1e-6

# name -> (evo command run in ../shared/fixtures, stats.json of --save_results)
EVO_CLI = {
    "fr2_ape": ("evo_ape tum evo/fr2_desk_groundtruth.txt evo/fr2_desk_ORB.txt -a",
        {"rmse": 0.008118977562045396, "mean": 0.007491776870216619, "median": 0.0074146298293173854, "std": 0.0031290695070394156, "min": 0.00034963619840638655, "max": 0.024299593694385224}),
    "fr2_rpet": ("evo_rpe tum evo/fr2_desk_groundtruth.txt evo/fr2_desk_ORB.txt -a -r trans_part -d 1 -u f",
        {"rmse": 0.003490321374787296, "mean": 0.003038087417500972, "median": 0.0027502883862044903, "std": 0.00171824565848989, "min": 0.0001319690055880846, "max": 0.019484678920166885}),
    "fr2_rper": ("evo_rpe tum evo/fr2_desk_groundtruth.txt evo/fr2_desk_ORB.txt -a -r angle_deg -d 1 -u f",
        {"rmse": 0.28051922626732667, "mean": 0.22955611958091923, "median": 0.1878184571190636, "std": 0.16122972513953604, "min": 0.006038945919658329, "max": 1.2594035027080106}),
    "fr2mono_ape": ("evo_ape tum evo/fr2_desk_groundtruth.txt evo/fr2_desk_ORB_kf_mono.txt -as",
        {"rmse": 0.007729264783424151, "mean": 0.007103615951625692, "median": 0.007099822211334254, "std": 0.0030463378840978545, "min": 0.0012163596984312152, "max": 0.015688557595242313}),
    "fr2mono_rpet": ("evo_rpe tum evo/fr2_desk_groundtruth.txt evo/fr2_desk_ORB_kf_mono.txt -as -r trans_part -d 1 -u f --all_pairs",
        {"rmse": 0.007069324681400412, "mean": 0.005698826112083079, "median": 0.004931194320837705, "std": 0.004183148622186056, "min": 0.000570140246012192, "max": 0.035902583751541095}),
    "fr2mono_rper": ("evo_rpe tum evo/fr2_desk_groundtruth.txt evo/fr2_desk_ORB_kf_mono.txt -as -r angle_deg -d 1 -u f --all_pairs",
        {"rmse": 0.387091383249909, "mean": 0.33764218035227345, "median": 0.3039588717599408, "std": 0.18930794234075538, "min": 0.0542420238543898, "max": 0.9831285704635869}),
    "fr1_ape": ("evo_ape tum evo/freiburg1_xyz-groundtruth.txt evo/freiburg1_xyz-rgbdslam.txt -a",
        {"rmse": 0.013470088849733695, "mean": 0.012024498709110232, "median": 0.011183186775061079, "std": 0.006070809205890624, "min": 0.0009550461813178077, "max": 0.03475954589500904}),
    "fr1_rpet": ("evo_rpe tum evo/freiburg1_xyz-groundtruth.txt evo/freiburg1_xyz-rgbdslam.txt -a -r trans_part -d 1 -u f",
        {"rmse": 0.005764370848928318, "mean": 0.004815609470203963, "median": 0.0041388577993644255, "std": 0.003168260834346895, "min": 0.00017106115346215636, "max": 0.020865814532330103}),
    "fr1_rper": ("evo_rpe tum evo/freiburg1_xyz-groundtruth.txt evo/freiburg1_xyz-rgbdslam.txt -a -r angle_deg -d 1 -u f",
        {"rmse": 0.3536131610447985, "mean": 0.3003065811400405, "median": 0.2621389996694454, "std": 0.1867035751882509, "min": 0.01693714352371137, "max": 1.6332960623334538}),
    "fr1mono_ape": ("evo_ape tum evo/freiburg1_xyz-groundtruth.txt evo/freiburg1_xyz-ORB_kf_mono.txt -as",
        {"rmse": 0.00975458189868511, "mean": 0.008218698588816617, "median": 0.007909070259951356, "std": 0.005254032881924038, "min": 0.001876848097027465, "max": 0.027924001734076016}),
    "fr1mono_rpet": ("evo_rpe tum evo/freiburg1_xyz-groundtruth.txt evo/freiburg1_xyz-ORB_kf_mono.txt -as -r trans_part -d 1 -u f",
        {"rmse": 0.013834917845974076, "mean": 0.01205827516547714, "median": 0.01114185876756802, "std": 0.0067825475920548625, "min": 0.0017835316098131222, "max": 0.030228647349587433}),
    "fr1mono_rper": ("evo_rpe tum evo/freiburg1_xyz-groundtruth.txt evo/freiburg1_xyz-ORB_kf_mono.txt -as -r angle_deg -d 1 -u f",
        {"rmse": 0.8848489597243393, "mean": 0.7877250571083381, "median": 0.6521635615683905, "std": 0.4030470393501372, "min": 0.18531357955894356, "max": 1.7399584217516801}),
    "kitti00_ape": ("evo_ape kitti evo/KITTI_00_gt.txt evo/KITTI_00_ORB.txt -as",
        {"rmse": 0.937709073611404, "mean": 0.8726926319693136, "median": 0.8446910134863976, "std": 0.3430829008266512, "min": 0.17951466687995615, "max": 2.693499863613383}),
    "kitti00_rpet": ("evo_rpe kitti evo/KITTI_00_gt.txt evo/KITTI_00_ORB.txt -as -r trans_part -d 1 -u f",
        {"rmse": 0.027822453343562318, "mean": 0.01895297398533594, "median": 0.014375695516874015, "std": 0.020368448324943195, "min": 0.00023575389193085944, "max": 0.30439984661180564}),
    "kitti00_rper": ("evo_rpe kitti evo/KITTI_00_gt.txt evo/KITTI_00_ORB.txt -as -r angle_deg -d 1 -u f",
        {"rmse": 0.11497352125979238, "mean": 0.05958345492311422, "median": 0.041074405275336325, "std": 0.09832966231153824, "min": 0.0022435537758794108, "max": 2.196615406942412}),
    "kitti00_rpet100m": ("evo_rpe kitti evo/KITTI_00_gt.txt evo/KITTI_00_ORB.txt -a -r trans_part -d 100 -u m",
        {"rmse": 1.1939759245846715, "mean": 1.0544778257153993, "median": 0.9214941902755457, "std": 0.5600491260258743, "min": 0.27590912938470463, "max": 2.9596379599787306}),
    "koe1_09_ape": ("evo_ape kitti kitti-odom-eval/gt_poses/09.txt kitti-odom-eval/result/example_1/09.txt -as",
        {"rmse": 10.729499519279086, "mean": 8.596334487630028, "median": 7.780634588306901, "std": 6.420684800781981, "min": 0.678489711286227, "max": 24.24953234564721}),
    "koe1_09_rpet": ("evo_rpe kitti kitti-odom-eval/gt_poses/09.txt kitti-odom-eval/result/example_1/09.txt -as -r trans_part -d 1 -u f",
        {"rmse": 0.0721952462641849, "mean": 0.05423468998012077, "median": 0.040989727867431984, "std": 0.04765240797595114, "min": 0.002051571272637178, "max": 0.5230586839743034}),
    "koe1_09_rper": ("evo_rpe kitti kitti-odom-eval/gt_poses/09.txt kitti-odom-eval/result/example_1/09.txt -as -r angle_deg -d 1 -u f",
        {"rmse": 0.04411877333227781, "mean": 0.03744495517090244, "median": 0.032766976956694976, "std": 0.023331127117951548, "min": 0.001922676277421514, "max": 0.2791874300767314}),
    "koe1_10_ape": ("evo_ape kitti kitti-odom-eval/gt_poses/10.txt kitti-odom-eval/result/example_1/10.txt -as",
        {"rmse": 3.3562345882639275, "mean": 2.9718575234817974, "median": 2.699585097800591, "std": 1.5596068323727537, "min": 0.4534365337619354, "max": 6.507702769893538}),
    "koe1_10_rpet": ("evo_rpe kitti kitti-odom-eval/gt_poses/10.txt kitti-odom-eval/result/example_1/10.txt -as -r trans_part -d 1 -u f",
        {"rmse": 0.06105348881340157, "mean": 0.0466990657456772, "median": 0.03683292495982911, "std": 0.03932843443068982, "min": 0.0014183329343313339, "max": 0.29398623757874986}),
    "koe1_10_rper": ("evo_rpe kitti kitti-odom-eval/gt_poses/10.txt kitti-odom-eval/result/example_1/10.txt -as -r angle_deg -d 1 -u f",
        {"rmse": 0.05020015900014486, "mean": 0.04290667955897353, "median": 0.037918745214965736, "std": 0.026059025554755255, "min": 0.0034811406588335474, "max": 0.1905531251538928}),
}

# (case, gt, pred, align, all_pairs, delta, delta unit, golden prefix)
CASES = [
    ("fr2_desk ORB rgbd", "evo/fr2_desk_groundtruth.txt", "evo/fr2_desk_ORB.txt", "se3", False,
     1, "frames", "fr2"),
    ("fr2_desk ORB mono", "evo/fr2_desk_groundtruth.txt", "evo/fr2_desk_ORB_kf_mono.txt", "sim3",
     True, 1, "frames", "fr2mono"),
    ("fr1_xyz rgbdslam", "evo/freiburg1_xyz-groundtruth.txt", "evo/freiburg1_xyz-rgbdslam.txt",
     "se3", False, 1, "frames", "fr1"),
    ("fr1_xyz ORB mono", "evo/freiburg1_xyz-groundtruth.txt",
     "evo/freiburg1_xyz-ORB_kf_mono.txt", "sim3", False, 1, "frames", "fr1mono"),
    ("KITTI 00 ORB", "evo/KITTI_00_gt.txt", "evo/KITTI_00_ORB.txt", "sim3", False, 1, "frames",
     "kitti00"),
    ("kitti-odom-eval 09", "kitti-odom-eval/gt_poses/09.txt",
     "kitti-odom-eval/result/example_1/09.txt", "sim3", False, 1, "frames", "koe1_09"),
    ("kitti-odom-eval 10", "kitti-odom-eval/gt_poses/10.txt",
     "kitti-odom-eval/result/example_1/10.txt", "sim3", False, 1, "frames", "koe1_10"),
]


def _ours(fixtures: Path, gt: str, pred: str, **config) -> dict:
    result = run(PoseJob(gt=fixtures / gt, pred=fixtures / pred,
                         config=PoseConfig.from_preset("none", **config)))
    assert len(result.state["sequences"]) == 1
    return next(iter(result.state["sequences"].values()))


def _load_evo(fixtures: Path, gt: str, pred: str):
    if gt.startswith("evo/fr") or gt.startswith("evo/freiburg"):
        ref = file_interface.read_tum_trajectory_file(str(fixtures / gt))
        est = file_interface.read_tum_trajectory_file(str(fixtures / pred))
        return sync.associate_trajectories(ref, est)
    return (file_interface.read_kitti_poses_file(str(fixtures / gt)),
            file_interface.read_kitti_poses_file(str(fixtures / pred)))


def _evo_stats(ref, est, align: str, delta=1, unit=Unit.frames, all_pairs=False) -> dict:
    ref, est = copy.deepcopy(ref), copy.deepcopy(est)
    if align in ("se3", "sim3", "scale"):
        est.align(ref, correct_scale=align in ("sim3", "scale"),
                  correct_only_scale=align == "scale")
    elif align == "origin":
        est.align_origin(ref)
    out = {}
    for key, metric in (("ate", evo_metrics.APE(PoseRelation.translation_part)),
                        ("rpe_trans", evo_metrics.RPE(PoseRelation.translation_part, delta, unit,
                                                      all_pairs=all_pairs)),
                        ("rpe_rot_deg", evo_metrics.RPE(PoseRelation.rotation_angle_deg, delta,
                                                        unit, all_pairs=all_pairs))):
        metric.process_data((ref, est))
        out[key] = metric.get_all_statistics()
        out[key]["n"] = len(metric.error)
    return out


def _assert_stats(ours: dict, ref: dict, label: str) -> None:
    for k in STATS:
        assert ours[k] == pytest.approx(ref[k], rel=REL, abs=1e-15), f"{label} {k}"


@pytest.mark.parametrize("case", CASES, ids=[c[0] for c in CASES])
def test_golden_against_evo_api(shared_fixtures, case):
    _, gt, pred, align, all_pairs, delta, unit, _ = case
    ours = _ours(shared_fixtures, gt, pred, align=align, all_pairs=all_pairs, delta=delta,
                 delta_unit=unit)
    ref, est = _load_evo(shared_fixtures, gt, pred)
    evo = _evo_stats(ref, est, align, delta, Unit.frames, all_pairs)
    assert ours["n_poses"] == ref.num_poses
    for key in ("ate", "rpe_trans", "rpe_rot_deg"):
        assert ours[key]["n"] == evo[key]["n"]
        _assert_stats(ours[key], evo[key], f"{case[0]} {key}")


@pytest.mark.parametrize("case", CASES, ids=[c[0] for c in CASES])
def test_golden_against_evo_cli(shared_fixtures, case):
    _, gt, pred, align, all_pairs, delta, unit, prefix = case
    ours = _ours(shared_fixtures, gt, pred, align=align, all_pairs=all_pairs, delta=delta,
                 delta_unit=unit)
    for key, suffix in (("ate", "ape"), ("rpe_trans", "rpet"), ("rpe_rot_deg", "rper")):
        cmd, stats = EVO_CLI[f"{prefix}_{suffix}"]
        _assert_stats(ours[key], stats, cmd)


def test_golden_rpe_in_metres_against_evo(shared_fixtures):
    """evo_rpe -d 100 -u m (consecutive pairs by path length), and all pairs via the API."""
    gt, pred = "evo/KITTI_00_gt.txt", "evo/KITTI_00_ORB.txt"
    ours = _ours(shared_fixtures, gt, pred, align="se3", delta=100.0, delta_unit="m")
    cmd, stats = EVO_CLI["kitti00_rpet100m"]
    _assert_stats(ours["rpe_trans"], stats, cmd)
    ref, est = _load_evo(shared_fixtures, gt, pred)
    for all_pairs in (False, True):
        ours = _ours(shared_fixtures, gt, pred, align="se3", delta=100.0, delta_unit="m",
                     all_pairs=all_pairs)
        evo = _evo_stats(ref, est, "se3", 100.0, Unit.meters, all_pairs)
        for key in ("rpe_trans", "rpe_rot_deg"):
            assert ours[key]["n"] == evo[key]["n"]
            _assert_stats(ours[key], evo[key], f"100 m all_pairs={all_pairs} {key}")


@pytest.mark.parametrize("align", ["none", "origin", "scale", "se3"])
def test_every_alignment_against_evo_api(shared_fixtures, align):
    gt, pred = "evo/freiburg1_xyz-groundtruth.txt", "evo/freiburg1_xyz-rgbdslam.txt"
    ours = _ours(shared_fixtures, gt, pred, align=align)
    ref, est = _load_evo(shared_fixtures, gt, pred)
    evo = _evo_stats(ref, est, align)
    for key in ("ate", "rpe_trans", "rpe_rot_deg"):
        _assert_stats(ours[key], evo[key], f"{align} {key}")


def test_kitti_indexed_13_columns_against_evo_api(shared_fixtures):
    """kitti-odom-eval's 13-column result (frame index first, starting at frame 2): paired
    with GT by frame index; evo gets the same GT rows."""
    root = shared_fixtures / "kitti-odom-eval"
    for seq in ("09", "10"):
        ours = _ours(root, f"gt_poses/{seq}.txt", f"result/example_0/{seq}.txt", align="sim3")
        rows = np.loadtxt(root / "result" / "example_0" / f"{seq}.txt")
        frames = rows[:, 0].astype(int)
        gt = file_interface.read_kitti_poses_file(str(root / "gt_poses" / f"{seq}.txt"))
        ref = PosePath3D(poses_se3=[gt.poses_se3[f] for f in frames])
        est = PosePath3D(poses_se3=[np.vstack([r[1:].reshape(3, 4), [0, 0, 0, 1]])
                                    for r in rows])
        evo = _evo_stats(ref, est, "sim3")
        for key in ("ate", "rpe_trans", "rpe_rot_deg"):
            _assert_stats(ours[key], evo[key], f"{seq} {key}")


def test_monst3r_preset_matches_their_eval_metrics(shared_fixtures):
    """MonST3R's dust3r/utils/vo_eval.py eval_metrics, replayed with evo's API: pred stamps :=
    GT stamps when the lengths agree, associate, ape(align, correct_scale), rpe(all_pairs)."""
    import evo.main_ape as main_ape
    import evo.main_rpe as main_rpe

    for gt, pred in (("evo/freiburg1_xyz-groundtruth.txt", "evo/freiburg1_xyz-ORB_kf_mono.txt"),
                     ("evo/KITTI_00_gt.txt", "evo/KITTI_00_ORB.txt")):
        result = run(PoseJob(gt=shared_fixtures / gt, pred=shared_fixtures / pred,
                             config=PoseConfig.from_preset("monst3r")))
        if gt.endswith("KITTI_00_gt.txt"):
            from evo.core.trajectory import PoseTrajectory3D

            times = np.arange(4541, dtype=float)
            ref = PoseTrajectory3D(poses_se3=file_interface.read_kitti_poses_file(
                str(shared_fixtures / gt)).poses_se3, timestamps=times)
            est = PoseTrajectory3D(poses_se3=file_interface.read_kitti_poses_file(
                str(shared_fixtures / pred)).poses_se3, timestamps=times)
        else:
            ref = file_interface.read_tum_trajectory_file(str(shared_fixtures / gt))
            est = file_interface.read_tum_trajectory_file(str(shared_fixtures / pred))
        if est.timestamps.shape[0] == ref.timestamps.shape[0]:
            est.timestamps = ref.timestamps
        ref, est = sync.associate_trajectories(ref, est)
        ate = main_ape.ape(ref, est, pose_relation=PoseRelation.translation_part, align=True,
                           correct_scale=True).stats["rmse"]
        kw = dict(align=True, correct_scale=True, delta=1, delta_unit=Unit.frames,
                  rel_delta_tol=0.01, all_pairs=True)
        rot = main_rpe.rpe(ref, est, pose_relation=PoseRelation.rotation_angle_deg,
                           **kw).stats["rmse"]
        trans = main_rpe.rpe(ref, est, pose_relation=PoseRelation.translation_part,
                             **kw).stats["rmse"]
        m = next(iter(result.per_sequence.values()))
        assert m["ate_rmse"] == pytest.approx(ate, rel=REL)
        assert m["rpe_trans_rmse"] == pytest.approx(trans, rel=REL)
        assert m["rpe_rot_rmse_deg"] == pytest.approx(rot, rel=REL)


# --- kitti-odom-eval, re-implemented plainly -----------------------------------------------
def _koe_load(path: Path) -> dict:
    poses = {}
    for cnt, line in enumerate(path.read_text().splitlines()):
        values = [float(v) for v in line.split(" ") if v != ""]
        with_idx = len(values) == 13
        P = np.eye(4)
        for row in range(3):
            for col in range(4):
                P[row, col] = values[row * 4 + col + with_idx]
        poses[values[0] if with_idx else cnt] = P
    return poses


def _koe_umeyama(x, y, with_scale):
    m, n = x.shape
    mean_x, mean_y = x.mean(axis=1), y.mean(axis=1)
    sigma_x = 1.0 / n * (np.linalg.norm(x - mean_x[:, None]) ** 2)
    cov = np.zeros((m, m))
    for i in range(n):
        cov += np.outer(y[:, i] - mean_y, x[:, i] - mean_x)
    cov /= n
    u, d, v = np.linalg.svd(cov)
    s = np.eye(m)
    if np.linalg.det(u) * np.linalg.det(v) < 0:
        s[m - 1, m - 1] = -1
    r = u @ s @ v
    c = 1 / sigma_x * np.trace(np.diag(d) @ s) if with_scale else 1.0
    return r, mean_y - c * r @ mean_x, c


def kitti_odom_eval_reference(gt_path: Path, result_path: Path, alignment=None):
    """t_err (%), r_err (deg/100 m), segment count, as KittiEvalOdom.eval prints them."""
    pred, gt = _koe_load(result_path), _koe_load(gt_path)
    first = sorted(pred)[0]
    pred_0, gt_0 = pred[first], gt[first]
    for k in pred:
        pred[k] = np.linalg.inv(pred_0) @ pred[k]
        gt[k] = np.linalg.inv(gt_0) @ gt[k]
    if alignment in ("7dof", "6dof"):
        xyz_gt = np.array([gt[k][:3, 3] for k in pred]).T
        xyz_pred = np.array([pred[k][:3, 3] for k in pred]).T
        r, t, s = _koe_umeyama(xyz_pred, xyz_gt, alignment != "6dof")
        A = np.eye(4)
        A[:3, :3], A[:3, 3] = r, t
        for k in pred:
            pred[k][:3, 3] *= s
            pred[k] = A @ pred[k]
    keys = sorted(gt)
    dist = [0.0]
    for i in range(len(keys) - 1):
        P1, P2 = gt[keys[i]], gt[keys[i + 1]]
        dx, dy, dz = P1[0, 3] - P2[0, 3], P1[1, 3] - P2[1, 3], P1[2, 3] - P2[2, 3]
        dist.append(dist[i] + np.sqrt(dx ** 2 + dy ** 2 + dz ** 2))
    errs = []
    for f in range(0, len(gt), 10):
        for length in (100, 200, 300, 400, 500, 600, 700, 800):
            last = next((i for i in range(f, len(dist)) if dist[i] > dist[f] + length), -1)
            if last == -1 or last not in pred or f not in pred:
                continue
            d_gt = np.linalg.inv(gt[f]) @ gt[last]
            d_pred = np.linalg.inv(pred[f]) @ pred[last]
            E = np.linalg.inv(d_pred) @ d_gt
            c = 0.5 * (E[0, 0] + E[1, 1] + E[2, 2] - 1.0)
            r_err = np.arccos(max(min(c, 1.0), -1.0))
            t_err = np.sqrt(E[0, 3] ** 2 + E[1, 3] ** 2 + E[2, 3] ** 2)
            errs.append((r_err / length, t_err / length))
    errs = np.array(errs)
    return (errs[:, 1].mean() * 100, errs[:, 0].mean() / np.pi * 180 * 100, len(errs))


@pytest.mark.parametrize("example", ["example_0", "example_1"])
@pytest.mark.parametrize("align,koe_align", [("none", None), ("sim3", "7dof"), ("se3", "6dof")])
def test_kitti_t_err_r_err_against_kitti_odom_eval(shared_fixtures, example, align, koe_align):
    root = shared_fixtures / "kitti-odom-eval"
    result = run(PoseJob(gt=root / "gt_poses", pred=root / "result" / example,
                         config=PoseConfig.from_preset("kitti-odometry", align=align)))
    assert sorted(result.per_sequence) == ["09", "10"]
    t_all, r_all = [], []
    for seq in ("09", "10"):
        t_ref, r_ref, n_ref = kitti_odom_eval_reference(root / "gt_poses" / f"{seq}.txt",
                                                        root / "result" / example / f"{seq}.txt",
                                                        koe_align)
        m = result.per_sequence[seq]
        assert m["kitti_n_segments"] == n_ref
        # kitti-odom-eval re-expresses the GT through a general inverse of its 7-digit first
        # pose, which moves its Umeyama scale by ~1e-7 relative; still inside 1e-6
        assert m["kitti_t_err_pct"] == pytest.approx(t_ref, rel=REL)
        assert m["kitti_r_err_deg_per_100m"] == pytest.approx(r_ref, rel=REL)
        t_all.append(t_ref)
        r_all.append(r_ref)
    assert result.metrics["kitti_t_err_pct"] == pytest.approx(np.mean(t_all), rel=REL)
    assert result.metrics["kitti_r_err_deg_per_100m"] == pytest.approx(np.mean(r_all), rel=REL)


def test_kitti_00_segments_against_reference(shared_fixtures):
    root = shared_fixtures / "evo"
    result = run(PoseJob(gt=root / "KITTI_00_gt.txt", pred=root / "KITTI_00_ORB.txt",
                         config=PoseConfig.from_preset("kitti-odometry", align="none")))
    t_ref, r_ref, n_ref = kitti_odom_eval_reference(root / "KITTI_00_gt.txt",
                                                    root / "KITTI_00_ORB.txt")
    m = next(iter(result.per_sequence.values()))
    assert m["kitti_n_segments"] == n_ref
    assert m["kitti_t_err_pct"] == pytest.approx(t_ref, rel=REL)
    assert m["kitti_r_err_deg_per_100m"] == pytest.approx(r_ref, rel=REL)
    assert json.loads(result.to_json())["metrics"]["n_poses"] == 4541
