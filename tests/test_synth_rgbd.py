"""``vlrc-eval synth --scene room --rgbd scannet --rgbd replica`` (protocols/synth/rgbd.py): the
written RGB-D room read back by the dataset readers equals what was generated (poses, K, depth
within the uint16 quantisation, the -inf poses counted), the rendered depth lies on the mesh
(against a closed-form distance to the room's boxes written here), the dumps carry exactly
their known errors, and the colour model names the class a pixel sees."""
from __future__ import annotations

import numpy as np
import pytest

from _street import cli
from vlrc_eval.datasets.replica import ReplicaDataset
from vlrc_eval.datasets.scannet import ScanNetDataset
from vlrc_eval.errors import ConfigError
from vlrc_eval.protocols.synth.room import job_from_options, run
from vlrc_eval.synth import rgbd_room

N_FRAMES = 5


@pytest.fixture(scope="module")
def room(tmp_path_factory):
    out = tmp_path_factory.mktemp("rgbd_room")
    result = run(job_from_options(out, n_scenes=1, seed=0, rgbd=("scannet", "replica"),
                                  size="small", n_frames=N_FRAMES))
    rng = np.random.default_rng([0, 26])  # the generator's own stream (protocols/synth/rgbd.py)
    truth = rgbd_room.make_rgbd_room(rng)
    return out / "rgbd", truth, rgbd_room.walk(N_FRAMES, rng), result


def _dump(base, variant, scene="scene0000_00"):
    with np.load(base / "dumps" / variant / f"{scene}.npz") as d:
        return {k: d[k] for k in d.files}


def distance_to_boxes(boxes: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Plain reference: metres from each point to the nearest surface of axis-aligned boxes
    (a point outside: its distance to the box; inside: to the nearest face)."""
    best = np.full(len(points), np.inf)
    for lo, hi in boxes:
        out = np.linalg.norm(np.maximum(np.maximum(lo - points, points - hi), 0.0), axis=1)
        inside = np.min(np.minimum(points - lo, hi - points), axis=1)
        best = np.minimum(best, np.where(out > 0, out, inside))
    return best


def test_scannet_layout_reads_back_what_was_generated(room):
    base, truth, poses, result = room
    s = ScanNetDataset(base / "scannet", "scannet20").sequence("scene0000_00")
    assert s.frames().tolist() == list(range(N_FRAMES))
    assert s.image_hw == (484, 648) and s.depth_hw == (240, 320)
    cams = rgbd_room.cameras("small")
    np.testing.assert_array_equal(s.gt_intrinsics(0), cams["color"][0])
    assert s.invalid_pose_frames.tolist() == [3]
    assert result.per_sequence["rgbd/scannet/scene0000_00"]["invalid_pose_frames"] == [3]
    valid = np.array([i != 3 for i in range(N_FRAMES)])
    np.testing.assert_array_equal(s.gt_poses()[valid], poses[valid])  # 17-digit text: exact
    assert np.isnan(s.gt_poses()[3]).all()
    exact = _dump(base, "exact")
    for i in range(N_FRAMES):
        d = s.gt_depth(i)
        np.testing.assert_array_equal(d.K, cams["depth"][0])
        assert np.array_equal(d.depth > 0, exact["depth"][i] > 0)
        assert np.abs(d.depth - exact["depth"][i]).max() <= 0.0005 + 1e-6  # mm rounding
    # no ceiling is meshed: a view pitched level with the walls' top sees over them, and only
    # there has no depth (every hole's ray goes up)
    assert (exact["depth"] > 0).mean() > 0.95
    K = cams["depth"][0]
    for i in range(N_FRAMES):
        v, u = np.nonzero(exact["depth"][i] == 0)
        rays = np.stack([(u - K[0, 2]) / K[0, 0], (v - K[1, 2]) / K[1, 1], np.ones(len(u))])
        assert ((poses[i][:3, :3] @ rays)[2] > 0).all()


def test_replica_layout_reads_back_what_was_generated(room):
    base, _, poses, _ = room
    s = ReplicaDataset(base / "replica").sequence("room0")
    assert s.camera["source"].endswith("cam_params.json") and s.image_hw == (340, 600)
    np.testing.assert_array_equal(s.gt_intrinsics(0), [[300, 0, 299.5], [0, 300, 169.5],
                                                       [0, 0, 1]])
    np.testing.assert_array_equal(s.gt_poses(), poses)
    assert s.invalid_pose_frames.size == 0
    d = s.gt_depth(1)
    assert d.depth.shape == (340, 600) and (d.depth > 0).mean() > 0.95
    v, u = np.nonzero(d.depth == 0)  # the holes: over the walls' top (no ceiling meshed)
    K = s.gt_intrinsics(1)
    rays = np.stack([(u - K[0, 2]) / K[0, 0], (v - K[1, 2]) / K[1, 1], np.ones(len(u))])
    assert ((poses[1][:3, :3] @ rays)[2] > 0).all()
    assert ScanNetDataset(base / "scannet").sequence("scene0000_00").gt_depth(0).depth.max() \
        < 65535 / 6553.5  # every depth fits Replica's uint16


@pytest.mark.parametrize("layout", ["scannet", "replica"])
def test_rendered_depth_lies_on_the_mesh(room, layout):
    """Back-project every depth pixel with the GT pose and K: within the quantisation of the
    depth PNG (half a step along z, scaled to the ray) of the room's surfaces."""
    base, truth, _, _ = room
    if layout == "scannet":
        s, step = ScanNetDataset(base / "scannet").sequence("scene0000_00"), 1e-3
    else:
        s, step = ReplicaDataset(base / "replica").sequence("room0"), 1 / 6553.5
    for i in (0, 2):
        d = s.gt_depth(i)
        T = s.gt_poses()[i]
        v, u = np.nonzero(d.depth > 0)
        z = d.depth[v, u].astype(np.float64)
        rays = np.stack([(u - d.K[0, 2]) / d.K[0, 0], (v - d.K[1, 2]) / d.K[1, 1],
                         np.ones_like(z)], axis=1)
        world = (rays * z[:, None]) @ T[:3, :3].T + T[:3, 3]
        tol = 0.5 * step * np.linalg.norm(rays, axis=1) + 1e-5
        assert (distance_to_boxes(truth.boxes, world) <= tol).all()


def test_scene_points_are_the_mesh_with_its_labels(room):
    base, truth, _, _ = room
    from vlrc_eval.protocols.common.bench3d import benchmark

    for name in ("scannet20", "scannet200"):
        p = ScanNetDataset(base / "scannet", name).sequence("scene0000_00").scene_points()
        np.testing.assert_array_equal(p.xyz, truth.vertices.astype(np.float32))
        b = benchmark(name)
        ids = dict(zip(b.classes, b.ids))
        expect = np.array([ids[rgbd_room.CLASSES[k]] for k in truth.vertex_class])
        np.testing.assert_array_equal(p.labels, expect)
        assert len(np.unique(p.instances)) == len(truth.boxes)  # one instance a part
    r = ReplicaDataset(base / "replica").sequence("room0").scene_points()
    np.testing.assert_array_equal(r.xyz, truth.vertices.astype(np.float32))
    b = benchmark("replica")
    ids = dict(zip(b.classes, b.ids))
    expect = np.array([ids.get(rgbd_room.CLASSES[k], 0) for k in truth.vertex_class])
    np.testing.assert_array_equal(r.labels, expect)  # wall, floor, bookshelf: not Replica's


def test_mesh_holds_only_surfaces_a_camera_can_see(room):
    """No box's bottom or face against its wall, no floor under a box, no wall behind one
    (plain loops over the parts): no triangle's centroid lies on another part's box, no floor
    or wall vertex lies strictly inside a box's footprint or its face against the wall, and
    every part keeps vertices."""
    _, truth, _, _ = room
    V, T, part = truth.vertices, truth.triangles, truth.vertex_part
    assert len(truth.boxes) > 5 and set(np.unique(part)) == set(range(len(truth.boxes)))
    centroid = V[T].mean(axis=1)
    tri_part = part[T[:, 0]]
    for p, (lo, hi) in enumerate(truth.boxes):
        on = ((centroid >= lo - 1e-9) & (centroid <= hi + 1e-9)).all(axis=1)
        assert not (on & (tri_part != p)).any(), p
        if p >= 5:  # a furniture box: the room's floor and walls it covers
            inside = ((V >= lo - 1e-9) & (V <= hi + 1e-9)).all(axis=1)
            strict = ((V > lo + 1e-9) & (V < hi - 1e-9)).sum(axis=1) >= 2
            assert not (inside & strict & (part < 5)).any(), p
    furniture = truth.boxes[5:]
    against = ((furniture[:, 0, :2] == 0) | (furniture[:, 1, :2] == rgbd_room.ROOM[:2]))
    assert against.any(axis=1).all()  # each box stands against a wall
    assert len(np.unique(T)) == len(V)  # no vertex left without a triangle


def test_walk_sees_the_room(room):
    """The walk's views, rendered here and tested with OpenScene's mapping (depth test 0.25,
    border 10): over 95 % of the vertices kept by some frame (16 frames, the scannet-seg room
    tests' walk); frame i looks at pitch WALK_PITCH[i % 3]."""
    from vlrc_eval.geometry.fusion import map_vertices
    from vlrc_eval.synth.raycast import Renderer

    _, truth, _, _ = room
    poses = rgbd_room.walk(16, np.random.default_rng(1))
    forward = poses[:, :3, 2]
    np.testing.assert_allclose(np.arcsin(forward[:, 2]),
                               [rgbd_room.WALK_PITCH[i % 3] for i in range(16)], atol=1e-12)
    K, hw = rgbd_room.cameras("small")["depth"]
    renderer = Renderer(truth.mesh(0))
    seen = np.zeros(len(truth.vertices), bool)
    for T in poses:
        with np.errstate(invalid="ignore"):
            depth, _, _ = rgbd_room.render_view(renderer, K, hw, T, rgbd_room.palette())
        seen |= map_vertices(truth.vertices, T, K, depth).keep
    assert seen.mean() > 0.95, seen.mean()


def test_dumps_carry_their_known_errors(room):
    base, _, poses, _ = room
    from vlrc_eval.io.dumps import PredictionDump

    exact = _dump(base, "exact")
    K = rgbd_room.cameras("small")["depth"][0]
    np.testing.assert_array_equal(exact["poses"], poses)
    np.testing.assert_array_equal(exact["intrinsics"], K)
    np.testing.assert_array_equal(exact["frames"], np.arange(N_FRAMES))
    dump = PredictionDump.open(base / "dumps" / "exact" / "scene0000_00.npz", "scene0000_00")
    assert len(dump) == N_FRAMES
    scaled = _dump(base, "depth_scale_1.1")
    np.testing.assert_array_equal(scaled["depth"], exact["depth"] * np.float32(1.1))
    np.testing.assert_array_equal(scaled["poses"], poses)
    focal = _dump(base, "focal_1.1")
    np.testing.assert_array_equal(focal["intrinsics"][[0, 1], [0, 1]], K[[0, 1], [0, 1]] * 1.1)
    np.testing.assert_array_equal(focal["intrinsics"][:2, 2], K[:2, 2])
    errors = []
    for cm in (1, 3, 10):
        noisy = _dump(base, f"pose_noise_{cm}cm")
        np.testing.assert_array_equal(noisy["depth"], exact["depth"])
        errors.append(np.linalg.norm(noisy["poses"][:, :3, 3] - poses[:, :3, 3], axis=1).mean())
        R = np.einsum("nji,njk->nik", poses[:, :3, :3], noisy["poses"][:, :3, :3])
        assert np.allclose(np.einsum("nij,nkj->nik", R, R), np.eye(3), atol=1e-12)
    assert errors[0] < errors[1] < errors[2]


def test_colour_model_names_the_class_a_pixel_sees(room):
    """The room model (ONNX) on a written colour frame: the best cosine against the
    benchmark's text embeddings is the class the renderer saw at the cell's centre."""
    import onnxruntime as ort

    from vlrc_eval.io.images import read_rgb
    from vlrc_eval.models.sidecar import CLIP_MEAN, CLIP_STD
    from vlrc_eval.protocols.common.bench3d import benchmark
    from vlrc_eval.synth.raycast import Renderer

    base, truth, poses, _ = room
    rgb = read_rgb(base / "scannet" / "scene0000_00" / "color" / "0.jpg")
    x = ((rgb / 255.0 - np.array(CLIP_MEAN)) / np.array(CLIP_STD)).astype(np.float32)
    sess = ort.InferenceSession(str(base / "models" / "room_clip.onnx"),
                                providers=["CPUExecutionProvider"])
    f = sess.run(None, {"image": x.transpose(2, 0, 1)[None]})[0][0]  # (D, h, w)
    b = benchmark("scannet200")
    with np.load(base / "models" / "room_clip_text_scannet200.npz") as t:
        text, prompts = t["embeddings"], list(t["prompts"])
    assert prompts == [b.prompt.replace("[CLASS]", b.prompt_name(c)) for c in b.classes]
    pred = np.argmax(np.einsum("dhw,cd->chw", f, text), axis=0)
    K, hw = rgbd_room.cameras("small")["color"]
    with np.errstate(invalid="ignore"):
        _, cls, _ = rgbd_room.render_view(Renderer(truth.mesh(0)), K, hw, poses[0],
                                          rgbd_room.palette())
    seen = cls[1::4, 1::4][: pred.shape[0], : pred.shape[1]]  # each cell's centre pixels
    names = np.array(b.classes)[pred]
    right = names == np.array(rgbd_room.CLASSES)[seen]
    assert right.mean() > 0.97


def test_cli_rgbd_options_and_errors(tmp_path, capsys):
    code, _, err = cli(["synth", str(tmp_path / "a"), "--size", "small"], capsys)
    assert code == 1 and "--size: expected --rgbd and --size with --scene room only" in err
    code, _, err = cli(["synth", str(tmp_path / "b"), "--scene", "room", "--size", "small"],
                       capsys)
    assert code == 1 and "--size: expected --size with --rgbd, found no --rgbd" in err
    code, _, err = cli(["synth", str(tmp_path / "c"), "--scene", "room", "--rgbd", "scannet",
                        "--width", "10"], capsys)
    assert code == 1 and "--width: expected only --seed and --n-scenes" in err
    with pytest.raises(ConfigError, match=r"--n-frames: expected 2 .. 10000 frames"):
        job_from_options(tmp_path, rgbd=("scannet",), n_frames=1)
    with pytest.raises(ConfigError, match=r"--rgbd: expected scannet or replica"):
        job_from_options(tmp_path, rgbd=("kitti",))


def test_replica_rooms_have_their_dumps(room):
    base, _, poses, _ = room
    exact = _dump(base, "exact", "room0")
    s = ReplicaDataset(base / "replica").sequence("room0")
    np.testing.assert_array_equal(exact["poses"], poses)
    np.testing.assert_array_equal(exact["intrinsics"], s.gt_intrinsics(0))
    assert np.abs(s.gt_depth(4).depth - exact["depth"][4]).max() <= 0.5 / 6553.5 + 1e-6


def test_rgbd_leaves_every_other_file_byte_identical(room, tmp_path):
    """What --scene room writes without --rgbd: the same bytes with it (the rgbd rooms draw
    from their own stream and write under rgbd/ only)."""
    import hashlib

    base = room[0].parent
    run(job_from_options(tmp_path, n_scenes=1, seed=0))

    def digests(root, skip):
        return {str(p.relative_to(root)): hashlib.sha256(p.read_bytes()).hexdigest()
                for p in sorted(root.rglob("*")) if p.is_file() and skip not in p.parts}

    assert digests(base, "rgbd") == digests(tmp_path, "rgbd")


def test_colour_and_depth_cameras_see_one_scene(room):
    """A vertex the depth camera sees (OpenScene's visibility test with a tight tolerance, the
    depth being exact) projects in the colour camera onto a pixel rendered with its class
    (over 99 % of those 0.15 m off every place two classes meet, over 90 % of all: rounding to
    a pixel may cross an edge, and a cell across the room covers few pixels):
    the two cameras of the ScanNet layout share the pose and differ only in K and size."""
    from vlrc_eval.synth.raycast import Renderer

    base, truth, poses, _ = room
    s = ScanNetDataset(base / "scannet").sequence("scene0000_00")
    K, hw = rgbd_room.cameras("small")["color"]
    renderer = Renderer(truth.mesh(0))
    checked = 0
    for i in (0, 2):
        T, d = s.gt_poses()[i], s.gt_depth(i)
        cam = (truth.vertices - T[:3, 3]) @ T[:3, :3]  # R^T (x - t): world to camera
        z = cam[:, 2]
        front = z > 0.1
        u = np.rint(d.K[0, 0] * cam[front, 0] / z[front] + d.K[0, 2]).astype(int)
        v = np.rint(d.K[1, 1] * cam[front, 1] / z[front] + d.K[1, 2]).astype(int)
        h, w = d.depth.shape
        ok = (u >= 0) & (u < w) & (v >= 0) & (v < h)
        idx = np.flatnonzero(front)[ok]
        seen = np.abs(d.depth[v[ok], u[ok]] - z[idx]) <= 0.01
        idx = idx[seen]
        uc = np.rint(K[0, 0] * cam[idx, 0] / z[idx] + K[0, 2]).astype(int).clip(0, hw[1] - 1)
        vc = np.rint(K[1, 1] * cam[idx, 1] / z[idx] + K[1, 2]).astype(int).clip(0, hw[0] - 1)
        with np.errstate(invalid="ignore"):
            _, cls, _ = rgbd_room.render_view(renderer, K, hw, T, rgbd_room.palette())
        agree = cls[vc, uc] == truth.vertex_class[idx]
        box = truth.boxes[truth.vertex_part[idx]]
        gap = np.sort(np.abs(truth.vertices[idx][:, None] - box).min(axis=1), axis=1)[:, 1]
        for q, (lo, hi) in enumerate(truth.boxes):  # and off every other part's box
            out = np.maximum(np.maximum(lo - truth.vertices[idx], truth.vertices[idx] - hi), 0)
            mine = truth.vertex_part[idx] == q
            gap[~mine] = np.minimum(gap[~mine], np.linalg.norm(out[~mine], axis=1))
        interior = gap >= 0.15  # 0.15 m off where two classes meet
        assert len(idx) > 300 and agree.mean() > 0.9, (len(idx), agree.mean())
        assert interior.mean() > 0.5 and agree[interior].mean() > 0.99, agree[interior].mean()
        checked += len(idx)
    assert checked > 1000


def test_logits_model_names_the_class_a_pixel_sees(room):
    import json

    import onnxruntime as ort

    from vlrc_eval.io.images import read_rgb
    from vlrc_eval.models.sidecar import IMAGENET_MEAN, IMAGENET_STD

    base = room[0]
    rgb = read_rgb(base / "scannet" / "scene0000_00" / "color" / "1.jpg")
    side = json.loads((base / "models" / "room_segformer.json").read_text())
    assert side["output"] == "logits" and side["classes"] == list(rgbd_room.CLASSES)
    x = ((rgb / 255.0 - np.array(IMAGENET_MEAN)) / np.array(IMAGENET_STD)).astype(np.float32)
    sess = ort.InferenceSession(str(base / "models" / "room_segformer.onnx"),
                                providers=["CPUExecutionProvider"])
    logits = sess.run(None, {"image": x.transpose(2, 0, 1)[None]})[0][0]
    emb = ort.InferenceSession(str(base / "models" / "room_clip.onnx"),
                               providers=["CPUExecutionProvider"])
    xc = ((rgb / 255.0 - np.array([0.48145466, 0.4578275, 0.40821073]))
          / np.array([0.26862954, 0.26130258, 0.27577711])).astype(np.float32)
    f = emb.run(None, {"image": xc.transpose(2, 0, 1)[None]})[0][0]
    by_embedding = np.argmax(np.einsum("dhw,dk->khw", f, rgbd_room.room_basis()), axis=0)
    assert logits.shape[0] == len(rgbd_room.CLASSES)
    assert (np.argmax(logits, axis=0) == by_embedding).mean() > 0.999
