"""``vlrc-eval query`` building blocks: scores (cosine, LERF relevancy), voxels, labels, errors."""
import numpy as np
import pytest

from vlrc_eval.errors import ConfigError
from vlrc_eval.protocols.query import (CANONICAL_NEGATIVES, QueryConfig, cosine_scores,
                                       majority_labels, relevancy_scores, slug, target_class,
                                       voxelize)


def plain_lerf_relevancy(f, pos, negs, temperature=10.0):
    """Independent reference written after LERF's get_relevancy: per point, the softmax of
    (query, negative) similarities for every negative; keep the pair whose query probability
    is the smallest."""
    out = np.zeros((len(pos), len(f)))
    for q, t in enumerate(pos):
        for j, x in enumerate(f):
            x = x / np.linalg.norm(x)
            cq = x @ (t / np.linalg.norm(t))
            best = None
            for n in negs:
                cn = x @ (n / np.linalg.norm(n))
                e = np.exp(temperature * np.array([cq, cn]))
                p = e / e.sum()
                if best is None or p[0] < best[0]:
                    best = p
            out[q, j] = best[0]
    return out


def test_cosine_against_plain():
    rng = np.random.default_rng(0)
    f, t = rng.standard_normal((30, 8)), rng.standard_normal((3, 8))
    ref = np.array([[a @ b / np.linalg.norm(a) / np.linalg.norm(b) for a in f] for b in t])
    np.testing.assert_allclose(cosine_scores(f, t), ref, rtol=1e-5, atol=1e-6)


def test_relevancy_against_plain_lerf():
    rng = np.random.default_rng(0)
    f = rng.standard_normal((40, 6))
    pos, neg = rng.standard_normal((2, 6)), rng.standard_normal((4, 6))
    np.testing.assert_allclose(relevancy_scores(f, pos, neg), plain_lerf_relevancy(f, pos, neg),
                               rtol=1e-5, atol=1e-6)


def test_relevancy_half_means_no_better_than_a_negative():
    rng = np.random.default_rng(0)
    f = rng.standard_normal((10, 5))
    neg = rng.standard_normal((4, 5))
    # the query equal to one negative (and no negative closer): exactly 0.5 where it is hardest
    r = relevancy_scores(f, neg[:1], neg[:1])
    np.testing.assert_allclose(r, 0.5, atol=1e-6)
    assert (relevancy_scores(f, neg[:1], neg) <= 0.5 + 1e-6).all()
    assert CANONICAL_NEGATIVES == ("object", "things", "stuff", "texture")
    with pytest.raises(ConfigError, match="at least one negative phrase"):
        relevancy_scores(f, neg[:1], neg[:0])


def test_voxelize_groups_points_and_averages_positions():
    rng = np.random.default_rng(0)
    centres = np.array([[0.05, 0.05, 0.05], [1.05, 0.05, 0.05], [0.05, 2.05, 0.05]])
    pts = np.concatenate([c + rng.uniform(-0.04, 0.04, (20, 3)) for c in centres])
    out, index = voxelize(pts, 0.1)
    assert out.shape == (3, 3) and index.shape == (60,)
    groups = [set(index[i * 20:(i + 1) * 20].tolist()) for i in range(3)]
    assert all(len(g) == 1 for g in groups) and len(set.union(*groups)) == 3
    for i in range(3):
        j = index[i * 20]
        np.testing.assert_allclose(out[j], pts[i * 20:(i + 1) * 20].mean(axis=0), atol=1e-12)
    empty, idx = voxelize(np.zeros((0, 3)), 0.1)
    assert empty.shape == (0, 3) and idx.shape == (0,)


def test_majority_labels_against_plain():
    rng = np.random.default_rng(0)
    index = rng.integers(0, 12, 300)
    labels = rng.choice([0, 1, 13, 255], 300, p=[0.3, 0.2, 0.2, 0.3])
    labels[index == 5] = 255  # a voxel with only ignored pixels
    got = majority_labels(index, labels, 12)
    for v in range(12):
        lab = labels[index == v]
        lab = lab[lab != 255]
        if lab.size == 0:
            assert got[v] == 255
        else:
            counts = np.bincount(lab, minlength=19)
            assert got[v] == np.argmax(counts)


def test_slug_and_target_class():
    assert slug("Where are the cars?") == "where-are-the-cars"
    assert slug("???") == "query"
    assert target_class("car") == 13 and target_class(" Car ") == 13
    assert target_class("a photo of a road.") == 0
    assert target_class("where are the cars?") is None


@pytest.mark.parametrize("changes, match", [
    ({"score": "dot"}, "one of cosine, relevancy"),
    ({"voxel": 0.0}, "voxel size > 0"),
    ({"tau": float("nan")}, "finite threshold"),
    ({"window": 0}, "at least 1 frame"),
    ({"stride": 0}, "pixel stride >= 1"),
    ({"depth_ratio": -1.0}, "ratio > 0"),
    ({"visibility": "all"}, "one of bounds, depth"),
    ({"temperature": 0.0}, "temperature > 0"),
    ({"frames": "9:3"}, "0 <= START < STOP"),
])
def test_config_errors(changes, match):
    with pytest.raises(ConfigError, match=match):
        QueryConfig(**changes).validate()


def test_scatter_sum_against_plain():
    from vlrc_eval.protocols.query import scatter_sum

    rng = np.random.default_rng(0)
    index = rng.integers(0, 7, 100)
    values = rng.standard_normal((100, 3))
    ref = np.zeros((9, 3))
    for i, v in zip(index, values):
        ref[i] += v
    np.testing.assert_allclose(scatter_sum(index, values, 9), ref, atol=1e-12)


@pytest.mark.parametrize("stride", [1, 2])
def test_frame_heat_shows_each_pixels_voxel(stride):
    from types import SimpleNamespace

    from vlrc_eval.geometry.pinhole import GridMap
    from vlrc_eval.protocols.query import _Frame
    from vlrc_eval.protocols.query.outputs import frame_heat

    # image 8x12, depth grid 4x6 (half size): image pixel (u, v) reads cell (u/2-0.25, v/2-0.25)
    sq = SimpleNamespace(image_hw=(8, 12), depth_hw=(4, 6),
                         to_depth=GridMap.between((8, 12), (4, 6)))
    cols, rows = np.meshgrid(np.arange(0, 6, stride), np.arange(0, 4, stride))
    cells = np.stack([cols.ravel(), rows.ravel()], axis=1)
    keep = np.ones(len(cells), bool)
    keep[0] = False  # one cell without valid depth
    cells = cells[keep]
    voxel = np.arange(len(cells))[::-1].copy()
    scores = np.linspace(0.0, 1.0, len(cells))
    f = _Frame(frame=0, uv=np.zeros((len(cells), 2)), cells=cells, points=np.zeros((0, 3)),
               rgb=np.zeros((0, 3), np.uint8), labels=None, voxel=voxel)
    heat = frame_heat(f, scores, sq, stride)
    assert heat.shape == (8, 12)
    for (c, r), vox in zip(cells, voxel):
        u, v = sq.to_depth.to_image(np.float64(c), np.float64(r))  # the cell's centre pixel
        assert heat[int(round(v)), int(round(u))] == scores[vox]
    assert np.isnan(heat[0, 0])  # the pixels of the cell that was not lifted


def test_voxelize_matches_the_trace_loop_and_refuses_a_mismatch(monkeypatch):
    """The vectorised trace equals the per-voxel loop over Open3D's trace (points on voxel
    faces included), and a voxel whose member is not in its cell is an error, not a guess."""
    from types import SimpleNamespace

    from vlrc_eval import _lazy

    o3d = _lazy.open3d()
    rng = np.random.default_rng(2)
    pts = np.round(rng.normal(0, 3, (3000, 3)) * 10) / 10  # many points on voxel faces
    centres, index = voxelize(pts, 0.1)
    cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(pts))
    down, _, trace = cloud.voxel_down_sample_and_trace(0.1, pts.min(0) - 0.1,
                                                       pts.max(0) + 0.1, False)
    loop = np.empty(len(pts), np.int64)
    for j, members in enumerate(trace):
        loop[np.asarray(members)] = j
    np.testing.assert_array_equal(index, loop)
    np.testing.assert_array_equal(centres, np.asarray(down.points))

    def broken(voxel, lo, hi, approximate):  # every voxel names point 0 as its member
        d, cubic, tr = cloud.voxel_down_sample_and_trace(voxel, lo, hi, approximate)
        return d, np.zeros_like(np.asarray(cubic)), tr

    fake = SimpleNamespace(geometry=SimpleNamespace(PointCloud=lambda v: SimpleNamespace(
        voxel_down_sample_and_trace=broken)), utility=o3d.utility)
    monkeypatch.setattr(_lazy, "open3d", lambda: fake)
    with pytest.raises(RuntimeError, match="Open3D's voxels do not match"):
        voxelize(pts, 0.1)
