"""kitti-seg end to end on small generated KITTI-layout scenes (docs/design.md section 5)."""
import numpy as np
import pytest

from vlrc_eval.errors import ConfigError

from _seg_scenes import (K, PERFECT_SIDECAR, H, W, make_conv_model, plain_fused_logits,
                         write_kitti_scene)
from vlrc_eval.cityscapes import PALETTE
from vlrc_eval.io.images import read_rgb
from vlrc_eval.models.onnx_model import DenseModel
from vlrc_eval.protocols.kitti_seg import (KittiSegConfig, KittiSegJob, merge_results, run,
                                           summary_table)

N = 12


@pytest.fixture(scope="module")
def scene(tmp_path_factory):
    return write_kitti_scene(tmp_path_factory.mktemp("kseg"), n_frames=N)


@pytest.fixture(scope="module")
def blurry_model(scene):
    """A worse model: 2x pooled logits from perturbed palette weights (makes mistakes)."""
    rng = np.random.default_rng(0)
    q = np.asarray(PALETTE, float) / 255.0
    w = 40.0 * q + rng.normal(0, 6.0, q.shape)
    b = -20.0 * (q ** 2).sum(1) + rng.normal(0, 2.0, 19)
    return make_conv_model(scene.root / "models" / "blurry.onnx", weights=w, bias=b, pool=2,
                           sidecar=PERFECT_SIDECAR)


def _job(scene, tmp, **kw):
    config = kw.pop("config", KittiSegConfig())
    base = dict(kitti=scene.kitti, pred=scene.pred, model=scene.model, labels=scene.labels,
                cache=tmp / "cache")
    base.update(kw)
    return KittiSegJob(config=config, **base)


def test_perfect_geometry_and_logits_give_miou_1(scene, tmp_path):
    r = run(_job(scene, tmp_path))
    assert r.metrics["miou"] == 1.0 and r.metrics["macc"] == 1.0
    assert r.metrics["overall_acc"] == 1.0
    assert r.metrics["n_frames"] == N and r.stats["n_frames"] == N
    assert r.stats["n_points"] == sum(len(u) for u in scene.uv) == r.metrics["n_points"]
    names = [c["name"] for c in r.per_class]
    assert names[0] == "road" and len(names) == 19
    assert r.per_class[1] == {"name": "sidewalk", "iou": None, "acc": None, "support": 0}
    assert set(r.state) == {"confusion", "per_sequence", "frames", "unseen",
                            "unseen_per_sequence", "coverage"}
    assert sum(r.state["unseen"]) == 0  # the target always counts: every point is seen
    assert np.asarray(r.state["confusion"]).sum() == r.stats["n_points"]
    for key in ("model_runs", "seconds_network", "seconds_lifting", "seconds_io"):
        assert key in r.stats
    rows, cols, title = summary_table(r)
    assert rows[-1]["name"].startswith("mean") and "window 10" in title


def test_cache_reuse_second_run_runs_no_network(scene, tmp_path):
    first = run(_job(scene, tmp_path))
    assert first.stats["model_runs"] == N
    second = run(_job(scene, tmp_path))
    assert second.stats["model_runs"] == 0 and second.stats["cache_hits"] == N
    assert second.state == first.state


def test_mean_logits_matches_plain_loop(scene, blurry_model, tmp_path):
    cfg = KittiSegConfig(window=5)
    r = run(_job(scene, tmp_path, model=blurry_model, config=cfg))
    model = DenseModel.open(blurry_model)
    maps = []
    for i in range(N):
        rgb = read_rgb(scene.kitti / "sequences" / "00" / "image_2" / f"{i:06d}.png")
        maps.append(model.run(rgb).transpose(1, 2, 0).astype(np.float16).astype(np.float32))
    cm = np.zeros((19, 19), np.int64)
    for t in range(N):
        lab = scene.label_maps[t]
        for u, v in scene.uv[t]:
            fused, _ = plain_fused_logits(int(u), int(v), t, list(scene.depth), scene.poses,
                                          [K] * N, maps, (H, W), window=5)
            cm[lab[v, u], int(np.argmax(fused))] += 1
    np.testing.assert_array_equal(np.asarray(r.state["confusion"]), cm)
    assert r.metrics["miou"] < 1.0  # the blurry model makes mistakes, so the test can fail


def test_scaling_depth_and_translation_changes_nothing(scene, blurry_model, tmp_path):
    scaled = write_kitti_scene(tmp_path / "scaled", n_frames=N, dump_depth_scale=3.5,
                               dump_translation_scale=3.5, model=False)
    for vis in ("bounds", "depth"):
        cfg = KittiSegConfig(visibility=vis)
        a = run(_job(scene, tmp_path, model=blurry_model, config=cfg))
        b = run(_job(scaled, tmp_path, model=blurry_model, config=cfg))
        assert a.state["confusion"] == b.state["confusion"]


def test_world_to_camera_poses_lower_the_score(scene, tmp_path):
    inverted = write_kitti_scene(tmp_path / "inv", n_frames=N, invert_poses=True, model=False)
    good = run(_job(scene, tmp_path))
    bad = run(_job(inverted, tmp_path, model=scene.model))
    assert bad.metrics["miou"] < good.metrics["miou"] - 0.05


def test_shard_merge_equals_single_run(scene, blurry_model, tmp_path):
    cfg = KittiSegConfig(window=4)
    whole = run(_job(scene, tmp_path, model=blurry_model, config=cfg))
    shards = [run(_job(scene, tmp_path, model=blurry_model, config=cfg, shard=(i, 3)))
              for i in range(3)]
    assert sum(s.stats["n_frames"] for s in shards) == N
    merged = merge_results(shards[::-1])
    assert merged.state["confusion"] == whole.state["confusion"]
    assert merged.metrics == whole.metrics
    assert merged.per_class == whole.per_class and merged.per_sequence == whole.per_sequence
    from vlrc_eval.errors import IncompatibleStateError
    with pytest.raises(IncompatibleStateError, match="frame .* of 00 twice"):
        merge_results([shards[0], shards[0]])
    other = run(_job(scene, tmp_path, model=blurry_model, config=KittiSegConfig(window=3),
                     shard=(1, 3)))
    with pytest.raises(IncompatibleStateError, match="different window"):
        merge_results([shards[0], other])


def test_frames_and_stride_select_targets(scene, tmp_path):
    r = run(_job(scene, tmp_path, config=KittiSegConfig(frames="2:9", frame_stride=3)))
    assert r.state["frames"] == {"00": [2, 5, 8]}
    assert r.stats["n_points"] == sum(len(scene.uv[i]) for i in (2, 5, 8))


def test_other_fusions_and_depth_visibility_run(scene, tmp_path):
    for fusion in ("mean-probs", "confidence", "vote"):
        r = run(_job(scene, tmp_path, config=KittiSegConfig(fusion=fusion, frames="0:3")))
        assert r.metrics["miou"] == 1.0
    r = run(_job(scene, tmp_path, config=KittiSegConfig(visibility="depth", frames="0:3")))
    assert r.metrics["miou"] == 1.0


def test_regions_from_mask_folder_and_slic(scene, tmp_path):
    from _seg_scenes import write_png
    masks = tmp_path / "masks"
    for i, lab in enumerate(scene.label_maps):
        write_png(masks / "00" / f"{i:06d}.png", lab.astype(np.uint16) * 7)  # region = label
    r = run(_job(scene, tmp_path, config=KittiSegConfig(regions=str(masks), frames="0:4")))
    assert r.metrics["miou"] == 1.0
    r = run(_job(scene, tmp_path, config=KittiSegConfig(regions="slic", frames="0:2")))
    assert r.metrics["overall_acc"] > 0.8


def test_pool_regions_is_region_mean():
    from vlrc_eval.protocols.kitti_seg import pool_regions
    rng = np.random.default_rng(0)
    scores = rng.standard_normal((6, 8, 3)).astype(np.float32)
    ids = np.repeat(np.repeat(rng.integers(0, 4, (3, 4)), 4, 0), 4, 1)  # 12 x 16 image
    fmap = pool_regions(scores, ids, (12, 16))
    from vlrc_eval.geometry.lifting import FeatureMap
    dense = FeatureMap.from_dense(scores, (12, 16))
    v, u = np.mgrid[0:12, 0:16]
    per_pixel = dense.sample(u.ravel(), v.ravel())
    for region in np.unique(ids):
        ref = per_pixel[ids.ravel() == region].mean(0)
        got = fmap.sample(np.array([float(u[ids == region][0])]),
                          np.array([float(v[ids == region][0])]))[0]
        np.testing.assert_allclose(got, ref, atol=1e-5)


def test_labeler_labels_are_cached_by_content_never_written_as_a_folder(scene, tmp_path):
    seg = make_conv_model(tmp_path / "seg.onnx", sidecar=PERFECT_SIDECAR)
    a = run(_job(scene, tmp_path, labels=None, labeler=seg, config=KittiSegConfig(frames="0:3")))
    assert a.stats["model_runs"] == 3 + 10  # 3 label maps + the dense model on window 0..9
    assert a.metrics["miou"] == 1.0 and a.inputs["labels_from"] == "labeler"
    assert not (tmp_path / "cache" / "labels").exists()  # no folder keyed by sequence/frame
    b = run(_job(scene, tmp_path, labels=None, labeler=seg, config=KittiSegConfig(frames="0:3")))
    assert b.stats["model_runs"] == 0 and b.state == a.state  # labels from the output cache
    with pytest.raises(ConfigError, match="one source of pseudo labels.*--labels and "
                       "--labeler"):
        run(_job(scene, tmp_path, labels=tmp_path / "made", labeler=seg))


def test_evalset_scores_the_same_points(scene, tmp_path):
    from vlrc_eval.protocols.make_evalset import MakeEvalsetJob, run as make
    made = make(MakeEvalsetJob(kitti=scene.kitti, out=tmp_path / "es", labels=scene.labels))
    assert made.metrics["n_points"] == sum(len(u) for u in scene.uv)
    a = run(_job(scene, tmp_path))
    b = run(_job(scene, tmp_path, labels=None, evalset=tmp_path / "es"))
    assert a.state == b.state


def test_embedding_model_with_text_npz(scene, tmp_path):
    emb = make_conv_model(tmp_path / "emb.onnx", sidecar={**PERFECT_SIDECAR,
                                                          "output": "embeddings"})
    # the palette classifier's logits as 19-d features; text = one-hot rows
    from vlrc_eval.models.text import class_prompts
    from vlrc_eval.cityscapes import CLASSES
    np.savez(tmp_path / "text.npz", prompts=np.array(class_prompts(CLASSES)),
             embeddings=np.eye(19) * 5 + 1.0)
    r = run(_job(scene, tmp_path, model=emb, text_embeddings=tmp_path / "text.npz",
                 config=KittiSegConfig(frames="0:3")))
    assert r.inputs["model_output"] == "embeddings" and r.metrics["overall_acc"] > 0.9


def test_save_clouds_writes_labelled_ply(scene, tmp_path):
    r = run(_job(scene, tmp_path, save_clouds=tmp_path / "clouds",
                 config=KittiSegConfig(frames="0:2")))
    from vlrc_eval.io.pointclouds import read_ply
    cloud = read_ply(tmp_path / "clouds" / "00" / "000000.ply")
    valid = (scene.depth[0] > 0).sum()
    assert len(cloud) == valid
    # the lifted points are the rendered surfaces: the ground sits at y = +1.5
    road = cloud[cloud["label"] == 0]
    np.testing.assert_allclose(road["y"], 1.5, atol=1e-3)
    assert tuple(road[0][["red", "green", "blue"]]) == PALETTE[0]
    assert r.metrics["miou"] == 1.0


def test_invalid_depth_frame_scores_the_target_view_alone(scene, blurry_model, tmp_path):
    holes = write_kitti_scene(tmp_path / "holes", n_frames=N, model=False)
    with np.load(holes.pred / "00.npz") as d:
        arrays = {k: d[k] for k in d.files}
    arrays["depth"][4] = 0.0
    np.savez(holes.pred / "00.npz", **arrays)
    r = run(_job(holes, tmp_path, model=blurry_model, config=KittiSegConfig(frames="4:5")))
    rgb = read_rgb(holes.kitti / "sequences" / "00" / "image_2" / "000004.png")
    own = DenseModel.open(blurry_model).run(rgb).transpose(1, 2, 0)
    own = own.astype(np.float16).astype(np.float32)
    uv, lab = scene.uv[4], scene.label_maps[4]
    pred = [int(np.argmax(__import__("_seg_scenes")._plain_bilinear(own, u, v, (H, W))))
            for u, v in uv]
    cm = np.zeros((19, 19), np.int64)
    np.add.at(cm, (lab[uv[:, 1], uv[:, 0]], pred), 1)
    np.testing.assert_array_equal(np.asarray(r.state["confusion"]), cm)


def test_classes_file(scene, tmp_path):
    from vlrc_eval.cityscapes import CLASSES
    from vlrc_eval.errors import ConfigError
    from vlrc_eval.protocols.kitti_seg import classes_option
    path = tmp_path / "classes.txt"
    path.write_text("\n".join(CLASSES) + "\n")
    assert classes_option(str(path)) == CLASSES
    path.write_text("road\ncar\n")
    with pytest.raises(ConfigError, match="19 class names"):
        KittiSegConfig(classes=classes_option(str(path))).validate()
    with pytest.raises(ConfigError, match="'cityscapes' or a file"):
        classes_option(str(tmp_path / "none.txt"))


def test_folder_dump_at_half_resolution(scene, tmp_path):
    """A folder dump (depth/%06d.npy, poses.txt, intrinsics.txt) whose depth is on a half-size
    grid with its own K: the LiDAR pixels map to the grid by docs/design.md section 1."""
    from _seg_scenes import corridor, render
    from vlrc_eval.geometry.pinhole import GridMap
    gm = GridMap.between((H, W), (H // 2, W // 2))
    K_half = gm.scale_K(K)
    pred = tmp_path / "pred" / "00"
    (pred / "depth").mkdir(parents=True)
    for i, T in enumerate(scene.poses):
        np.save(pred / "depth" / f"{i:06d}.npy", render(corridor(), T, K_half, (H // 2, W // 2))[0])
    (pred / "poses.txt").write_text("".join(" ".join(f"{x:.12e}" for x in T[:3].ravel()) + "\n"
                                            for T in scene.poses))
    (pred / "intrinsics.txt").write_text(f"{K_half[0, 0]} {K_half[1, 1]} {K_half[0, 2]} "
                                         f"{K_half[1, 2]}\n")
    r = run(_job(scene, tmp_path, pred=tmp_path / "pred"))
    assert r.metrics["overall_acc"] > 0.98


@pytest.mark.parametrize("crop,grid,visibility", [
    ((0, 0, 64, 48), (24, 32), "bounds"),     # a pure resize (half resolution)
    ((4, 6, 56, 36), (18, 28), "depth"),      # a crop, resized
    ((8, 4, 48, 40), (40, 48), "bounds"),     # a crop at full resolution
    ((-4, -2, 72, 52), (26, 36), "depth"),    # a padded crop (leaves the image), resized
])
def test_cropped_and_resized_depth_grids_match_plain_loop(scene, blurry_model, tmp_path, crop,
                                                          grid, visibility):
    """A dump whose depth grid is a meta.json crop/resize of the image, rendered exactly at
    that grid with its own K: the confusion matrix equals the plain loop's, entry for entry."""
    import json as _json

    from _seg_scenes import corridor, render
    from vlrc_eval.geometry.pinhole import GridMap

    hd, wd = grid
    K_grid = GridMap.between((H, W), (hd, wd), crop).scale_K(K)
    depths = [render(corridor(), T, K_grid, (hd, wd))[0] for T in scene.poses]
    pred = tmp_path / "pred"
    pred.mkdir()
    np.savez(pred / "00.npz", depth=np.stack(depths), poses=scene.poses, intrinsics=K_grid,
             meta=np.array(_json.dumps({"crop": list(crop), "resize": [wd, hd]})))
    cfg = KittiSegConfig(window=5, visibility=visibility, frames="0:5")
    r = run(_job(scene, tmp_path, model=blurry_model, pred=pred, config=cfg))
    model = DenseModel.open(blurry_model)
    maps = []
    for i in range(N):
        rgb = read_rgb(scene.kitti / "sequences" / "00" / "image_2" / f"{i:06d}.png")
        maps.append(model.run(rgb).transpose(1, 2, 0).astype(np.float16).astype(np.float32))
    inv = [np.linalg.inv(T) for T in scene.poses]
    cm = np.zeros((19, 19), np.int64)
    for t in range(5):
        lab = scene.label_maps[t]
        for u, v in scene.uv[t]:
            fused, _ = plain_fused_logits(int(u), int(v), t, depths, scene.poses, [K_grid] * N,
                                          maps, (H, W), window=5, visibility=visibility,
                                          inv_poses=inv, crop=crop)
            cm[lab[v, u], int(np.argmax(fused))] += 1
    np.testing.assert_array_equal(np.asarray(r.state["confusion"]), cm)
    assert cm.sum() == sum(len(scene.uv[t]) for t in range(5))


def test_shards_with_another_sidecar_of_the_same_onnx_do_not_merge(scene, tmp_path):
    """The .onnx's sha256 alone does not say how it was run: the inference mode is part of the
    result's identity (inputs.model_setup_sha256)."""
    import json
    import shutil

    from vlrc_eval.errors import IncompatibleStateError

    slid = tmp_path / "slid" / "model.onnx"
    slid.parent.mkdir()
    shutil.copy(scene.model, slid)
    side = json.loads(scene.model.with_suffix(".json").read_text()) \
        if scene.model.with_suffix(".json").is_file() else {}
    side["slide"] = {"crop": [32, 48], "stride": [24, 40]}
    slid.with_suffix(".json").write_text(json.dumps(side))
    cfg = KittiSegConfig(window=4)
    a = run(_job(scene, tmp_path, config=cfg, shard=(0, 2)))
    b = run(_job(scene, tmp_path, model=slid, config=cfg, shard=(1, 2)))
    assert a.inputs["model_sha256"] == b.inputs["model_sha256"]
    assert a.inputs["model_setup_sha256"] != b.inputs["model_setup_sha256"]
    assert b.inputs["model_mode"] == {"slide": {"crop": [32, 48], "stride": [24, 40]}}
    with pytest.raises(IncompatibleStateError, match="different model_setup_sha256"):
        merge_results([a, b])
