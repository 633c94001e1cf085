"""Conformance rows of the 3D paths (docs/conformance.md): every seg3d benchmark preset, and
every ground-truth file form of pointmap, score the exact prediction perfectly; a relabelling
with a known effect has exactly that effect."""
from __future__ import annotations

import numpy as np
import pytest

from _street import ok
from test_pointmap import _gt_arrays
from vlrc_eval.protocols.common.bench3d import benchmark, benchmark_names


def _labels(name: str, n: int = 4000) -> np.ndarray:
    """(n,) int64 raw label ids: every valid id of the benchmark at least a few times."""
    ids = np.array(benchmark(name).ids)
    rng = np.random.default_rng(0)
    return rng.permutation(np.concatenate([np.repeat(ids, 5), rng.choice(ids, n)]))


@pytest.mark.parametrize("name", benchmark_names())
@pytest.mark.parametrize("form", [".npy", ".txt"])
def test_every_benchmark_exact_labels_score_perfectly(name, form, tmp_path, capsys):
    labels = _labels(name)
    for folder, values in (("gt", labels), ("pred", labels)):
        (tmp_path / folder).mkdir()
        if form == ".npy":
            np.save(tmp_path / folder / "scene0000_00.npy", values)
        else:
            np.savetxt(tmp_path / folder / "scene0000_00.txt", values, fmt="%d")
    r = ok(["seg3d", "--benchmark", name, "--gt", tmp_path / "gt", "--pred",
            tmp_path / "pred"], capsys)
    assert r["metrics"]["miou"] == r["metrics"]["macc"] == r["metrics"]["overall_acc"] == 1.0
    assert r["metrics"]["n_present_classes"] == len(benchmark(name).classes)


@pytest.mark.parametrize("name", benchmark_names())
def test_every_benchmark_one_class_relabelled_has_its_known_iou(name, tmp_path, capsys):
    b = benchmark(name)
    labels = _labels(name)
    a, c = b.ids[0], b.ids[1]  # every point of class a predicted as class c
    pred = np.where(labels == a, c, labels)
    for folder, values in (("gt", labels), ("pred", pred)):
        (tmp_path / folder).mkdir()
        np.save(tmp_path / folder / "scene0000_00.npy", values)
    r = ok(["seg3d", "--benchmark", name, "--gt", tmp_path / "gt", "--pred",
            tmp_path / "pred"], capsys)
    rows = {row["name"] if "name" in row else row["class"]: row for row in r["per_class"]}
    n_a, n_c = int((labels == a).sum()), int((labels == c).sum())
    assert rows[b.classes[0]]["iou"] == 0.0
    assert rows[b.classes[1]]["iou"] == pytest.approx(n_c / (n_a + n_c), abs=1e-12)
    assert r["metrics"]["overall_acc"] == pytest.approx(1 - n_a / len(labels), abs=1e-12)


def _world_cloud(tiny_street):
    from vlrc_eval.geometry.pinhole import unproject
    from vlrc_eval.geometry.transforms import transform_points

    depth, poses, K = _gt_arrays(tiny_street)
    N, H, W = depth.shape
    v, u = np.mgrid[0:H, 0:W]
    uv = np.stack([u.ravel(), v.ravel()], 1).astype(float)
    pts = [transform_points(poses[i], unproject(uv, depth[i].ravel(), K))[depth[i].ravel() > 0]
           for i in range(N)]
    return np.concatenate(pts)


@pytest.mark.parametrize("suffix", [".pcd", ".xyz", ".xyzn", ".xyzrgb", ".pts"])
def test_pointmap_gt_cloud_file_forms_score_the_exact_dump_perfectly(tiny_street, suffix,
                                                                     tmp_path, capsys):
    import open3d as o3d

    pts = _world_cloud(tiny_street)
    pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(pts))
    pcd.normals = o3d.utility.Vector3dVector(np.tile([0.0, 0.0, 1.0], (len(pts), 1)))
    pcd.colors = o3d.utility.Vector3dVector(np.full((len(pts), 3), 0.5))  # .xyzn / .xyzrgb
    path = tmp_path / f"gt{suffix}"
    with o3d.utility.VerbosityContextManager(o3d.utility.VerbosityLevel.Error):
        assert o3d.io.write_point_cloud(str(path), pcd)
    r = ok(["pointmap", "--gt", path, "--pred", tiny_street / "gt" / "00", "--align", "none"],
           capsys)
    # text forms keep ~6-7 significant digits: 1e-4 m on a street of tens of metres
    assert r["metrics"]["accuracy_mean"] < 1e-4 and r["metrics"]["completeness_mean"] < 1e-4
    assert r["metrics"]["completion_ratio"] == 1.0


@pytest.mark.parametrize("suffix", [".ply", ".obj", ".stl", ".off", ".gltf"])
def test_pointmap_gt_mesh_file_forms_score_the_exact_dump_perfectly(tiny_street, suffix,
                                                                    tmp_path, capsys):
    """A mesh whose vertices are the exact cloud (triangles over consecutive points): its
    vertices are the ground truth."""
    import open3d as o3d

    pts = _world_cloud(tiny_street)
    n = len(pts) - len(pts) % 3
    mesh = o3d.geometry.TriangleMesh(o3d.utility.Vector3dVector(pts[:n]),
                                     o3d.utility.Vector3iVector(np.arange(n).reshape(-1, 3)))
    if suffix == ".stl":
        mesh.compute_triangle_normals()  # STL stores one normal a facet
    path = tmp_path / f"gt{suffix}"
    with o3d.utility.VerbosityContextManager(o3d.utility.VerbosityLevel.Error):
        assert o3d.io.write_triangle_mesh(str(path), mesh)
    r = ok(["pointmap", "--gt", path, "--pred", tiny_street / "gt" / "00", "--align", "none"],
           capsys)
    assert r["inputs"]["sequences"]
    # the dump's cloud has up to two points more than the mesh's vertices (n is a multiple of
    # 3); float32 (glTF, PLY, STL) or printed (OBJ, OFF) coordinates: below 1e-4 m
    assert r["metrics"]["completeness_mean"] < 1e-4
    assert r["metrics"]["accuracy_median"] < 1e-4


def test_pointmap_refuses_glb_with_the_fix(tiny_street, tmp_path, capsys):
    """Open3D cannot read back the .glb it writes: the suffix is refused, not half-read."""
    from _street import cli

    (tmp_path / "gt.glb").write_bytes(b"glTF")
    code, _, err = cli(["pointmap", "--gt", tmp_path / "gt.glb", "--pred",
                        tiny_street / "gt" / "00"], capsys)
    assert code == 1 and "gt.glb" in err and ".gltf" in err
