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
    assert written == ["00/000001.png", "00/000002.png", "confusion.png", "coverage.png"]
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
