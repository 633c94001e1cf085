"""Where ``vlrc-eval intrinsics`` finds each sequence's intrinsics (docs/design.md section 3).

A file or sequence folder (a Sintel folder of ``.cam``, a KITTI sequence folder with its
calibration, a dump), a KITTI ROOT (its ``sequences`` folder), or a folder of those. The
formats are read by io/intrinsics_files.py; the KITTI layout (which file is the calibration,
where the images beside it lie) is datasets/kitti.py's.
"""
from __future__ import annotations

from dataclasses import replace
from pathlib import Path

from ...datasets import kitti
from ...errors import FileFormatError
from ...io.intrinsics_files import IntrinsicsSeries, read_intrinsics


def _kitti_sequence_folder(path: Path) -> bool:
    """A folder holding a KITTI calibration, no Sintel .cam and no dump intrinsics (the order
    of io/intrinsics_files.py detect_intrinsics_format: Sintel first, dumps last)."""
    return (path.is_dir() and not any(f.suffix == ".cam" for f in path.iterdir())
            and kitti.calib_in_folder(path).is_file()
            and not (path / "intrinsics.txt").is_file()
            and not (path / "intrinsics.npy").is_file())


def read_sequence_intrinsics(path: str | Path, fmt: str | None = None,
                             camera: str = "P2") -> IntrinsicsSeries:
    """``read_intrinsics`` of one sequence's source; a KITTI sequence folder reads its
    calibration, and a KITTI calibration's size is that of the image_2 frames beside it."""
    from ...io.dumps import resolve_dump_path

    path = resolve_dump_path(Path(path))
    if path.is_dir() and (fmt == "kitti-calib" or (fmt is None
                                                    and _kitti_sequence_folder(path))):
        path, fmt = kitti.calib_in_folder(path), "kitti-calib"
    series = read_intrinsics(path, fmt, camera)
    if series.fmt == "kitti-calib":
        series = replace(series, size=kitti.calib_image_size(series.path))
    return series


def _is_intrinsics_sequence(path: Path) -> bool:
    from ...io.dumps import is_sequence_folder

    return path.is_dir() and (any(f.suffix == ".cam" for f in path.iterdir())
                              or kitti.calib_in_folder(path).is_file()
                              or is_sequence_folder(path))


def list_intrinsics(root: str | Path) -> tuple[dict[str, Path], bool]:
    """Sequence name -> intrinsics path under ``root``, and whether ``root`` is one sequence.

    ``root``: one file or sequence folder (Sintel folder of .cam, KITTI sequence folder with
    its calibration, dump), a KITTI ROOT, or a folder of those.
    """
    from ...io.dumps import resolve_dump_path

    root = resolve_dump_path(Path(root))
    if not root.exists():
        raise FileFormatError(where=root, expected="an intrinsics file or folder",
                              found="no such path", fix="check the path")
    if root.is_file() or _is_intrinsics_sequence(root):
        # a KITTI sequence's calibration is named after its sequence folder (00)
        name = root.parent.name if kitti.is_calib_file(root) else root.stem
        return {name if root.is_file() else root.name: root}, True
    root = kitti.sequences_folder(root) or root
    out = {}
    for child in sorted(root.iterdir()):
        if child.name.startswith("."):
            continue
        if child.is_dir() and _is_intrinsics_sequence(child):
            out[child.name] = child
        elif child.is_file() and child.suffix in (".txt", ".npy", ".npz", ".cam"):
            if child.stem in out:
                raise FileFormatError(where=child, expected="one intrinsics file per sequence",
                                      found=f"{out[child.stem].name} and {child.name}",
                                      fix="keep one file per sequence name")
            out[child.stem] = child
    if not out:
        raise FileFormatError(where=root, expected="intrinsics per sequence (.cam folders, "
                              f"KITTI {kitti.CALIB_FILE}, .npy, .txt or dumps)", found="none",
                              fix="pass an intrinsics file or a folder of them")
    return out, False
