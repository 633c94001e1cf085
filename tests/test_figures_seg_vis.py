"""``kitti-seg --save-vis DIR`` on a small synthetic street: one picture per evaluated frame and
the confusion matrix, through the protocol and through the CLI."""
from pathlib import Path

import cv2
import pytest

from vlrc_eval.cli.main import main


@pytest.fixture(scope="module")
def street(tmp_path_factory) -> Path:
    from vlrc_eval.protocols.synth import SynthConfig, SynthJob, run

    root = tmp_path_factory.mktemp("street_vis")
    run(SynthJob(root, SynthConfig(frames=4, width=320, height=96, lidar_azimuth=256)))
    return root


def args(street: Path, vis: Path) -> list[str]:
    models = street / "models"
    return ["kitti-seg", "--kitti", str(street), "--sequences", "00", "--pred",
            str(street / "gt"), "--model", str(models / "synth_clip.onnx"),
            "--text-embeddings", str(models / "synth_clip_text.npz"), "--labels",
            str(street / "labels"), "--cache", str(street / "cache"), "--frames", "1:3",
            "--window", "3", "--save-vis", str(vis), "--format", "json"]


def test_save_vis_writes_a_panel_per_frame_and_the_confusion(street, tmp_path, capsys):
    vis = tmp_path / "vis"
    with pytest.raises(SystemExit) as exc:
        main(args(street, vis))
    captured = capsys.readouterr()
    assert exc.value.code == 0, captured.err
    written = sorted(p.relative_to(vis).as_posix() for p in vis.rglob("*.png"))
    assert written == ["00/000001.png", "00/000002.png", "class_iou.png", "confusion.png",
                       "coverage.png"]
    for name in written:
        image = cv2.imread(str(vis / name))
        assert image is not None and min(image.shape[:2]) > 300, name
    # four stacked panels: the frame picture is much taller than one 320x96 image row
    frame = cv2.imread(str(vis / "00" / "000001.png"))
    assert frame.shape[0] > 2.5 * frame.shape[1] * 96 / 320


def test_without_save_vis_no_pictures(street, tmp_path, capsys):
    a = args(street, tmp_path / "vis")
    i = a.index("--save-vis")
    with pytest.raises(SystemExit) as exc:
        main(a[:i] + a[i + 2:])
    assert exc.value.code == 0, capsys.readouterr().err
    assert not (tmp_path / "vis").exists()


def test_vis_frames_picks_frames_off_the_main_loop_and_times_them(street, tmp_path, capsys):
    import json

    from vlrc_eval.vis.render_png import png_description

    vis = tmp_path / "vis"
    a = args(street, vis)
    a[a.index("1:3")] = "0:4"
    with pytest.raises(SystemExit) as exc:
        main(a + ["--vis-frames", "2,"])
    captured = capsys.readouterr()
    assert exc.value.code == 0, captured.err
    assert sorted(p.name for p in (vis / "00").glob("*.png")) == ["000002.png"]
    stats = json.loads(captured.out)["stats"]
    assert stats["n_pictures"] == 1 and stats["seconds_pictures"] > 0
    text = png_description(vis / "00" / "000002.png")
    assert "sequence 00, frame 2" in text and "reference: pseudo labels" in text
    assert "against the pseudo labels" in text
    assert "kitti-seg coverage (geometry pred, the pseudo labels, 4 frames)" in \
        png_description(vis / "coverage.png")
    assert "per-class IoU against the pseudo labels" in png_description(vis / "class_iou.png")


def test_vis_frames_parsing_and_even_spacing():
    from vlrc_eval.errors import ConfigError
    from vlrc_eval.protocols.common.pictures import parse_vis_frames, pick_frames

    assert parse_vis_frames(None) == 5 and parse_vis_frames("3") == 3
    assert parse_vis_frames("7,") == (7,) and parse_vis_frames("all") == "all"
    targets = list(range(0, 100, 2))  # 50 target frames
    assert pick_frames(targets, 3) == [0, 48, 98]  # first, middle, last
    assert pick_frames(targets, 1) == [50]
    assert len(pick_frames(targets, 5)) == 5 and pick_frames(targets, "all") == targets
    assert pick_frames(targets, (4, 5, 6)) == [4, 6]  # 5 is not a target
    for bad in ("0", "-1,", "x", "1.5"):
        with pytest.raises(ConfigError, match="--vis-frames"):
            parse_vis_frames(bad)


def test_lidar_labels_panel_draws_the_scored_reference(tmp_path):
    import numpy as np

    from vlrc_eval.vis.figures import save_seg_vis
    from vlrc_eval.vis.render_png import png_description

    rng = np.random.default_rng(0)
    rgb = rng.integers(0, 255, (48, 160, 3), dtype=np.uint8)
    uv = rng.uniform(0, 47, (30, 2))
    gt = rng.integers(0, 19, 30)
    pseudo = np.zeros((48, 160), np.uint8)
    p = save_seg_vis(tmp_path, "07", 3, rgb, pseudo, uv, gt, gt, np.ones((48, 160)),
                     lidar_labels=True)
    text = png_description(p)
    assert "reference: LiDAR labels (SemanticKITTI) at the 30 scored LiDAR points" in text
    assert "accuracy 100.0% against the LiDAR labels (SemanticKITTI)" in text
    assert "pseudo" not in text
