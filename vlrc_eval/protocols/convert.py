"""``vlrc-eval convert``: a model's own output files -> a docs/design.md section 2 prediction dump.

The converter (io/converters/<format>.py) reads depth, poses and K on the model's grid and
says which preprocessing the model's loader ran. With ``--image-size`` (the size of the images
the model was fed) the depth and K are mapped back to those images (``--resolution original``,
the default then): K through the crop/resize, depth resampled bilinearly with half-pixel
centres, 0 where the model saw nothing. ``--resolution model`` keeps the grid and writes the
crop/resize as ``meta.json`` instead. Without ``--image-size`` the grid is kept as it is.
"""
from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

from ..errors import ConfigError
from ..io.converters import FORMATS, converter
from ..io.converters.preprocess import RECIPES, depth_to_original, preprocess_for
from ..io.converters.writer import write_dump
from ..io.tables import Column
from ..schema import Result
from .common import options

RESOLUTIONS = ("original", "model")


def parse_size(text: str | None) -> tuple[int, int] | None:
    """'1242x375' -> (1242, 375); None stays None."""
    return options.parse_size(text, "--image-size", fix="give the original image size")


@dataclass(frozen=True)
class ConvertJob:
    """fmt: a key of io.converters.FORMATS. src: what the model wrote. out: the dump (a
    folder, or a file ending in .npz). image_size: (W, H) of the images fed to the model.
    preprocess: a preprocess.RECIPES name (default: the format's loader). resolution:
    original | model (default: original when image_size is known)."""

    fmt: str
    src: Path
    out: Path
    image_size: tuple[int, int] | None = None
    preprocess: str | None = None
    resolution: str | None = None
    quat_order: str = "wxyz"
    poses_are: str | None = None
    frame_start: int = 0
    frame_step: int = 1
    overwrite: bool = False

    def validate(self) -> None:
        if self.fmt not in FORMATS:
            raise ConfigError(where=f"--from {self.fmt}", expected=f"one of {', '.join(FORMATS)}",
                              found=repr(self.fmt), fix="pick the model that wrote SRC")
        if self.preprocess is not None and self.preprocess not in RECIPES:
            raise ConfigError(where=f"--preprocess {self.preprocess}",
                              expected=f"one of {', '.join(RECIPES)}", found=repr(self.preprocess),
                              fix="pick the preprocessing the model ran")
        if self.resolution is not None and self.resolution not in RESOLUTIONS:
            raise ConfigError(where=f"--resolution {self.resolution}",
                              expected="original or model", found=repr(self.resolution),
                              fix="pick one")
        if self.resolution == "original" and self.image_size is None:
            raise ConfigError(where="--resolution original", expected="--image-size WxH (the "
                              "size of the images the model was fed)", found="no --image-size",
                              fix="pass --image-size, or keep --resolution model")
        if self.frame_start < 0 or self.frame_step < 1:
            raise ConfigError(where="--frame-start/--frame-step", expected="start >= 0 and "
                              "step >= 1", found=f"{self.frame_start}/{self.frame_step}",
                              fix="give the dataset index of the first frame and the stride")


def job_from_options(src, out, *, source_format, image_size=None, preprocess=None,
                     resolution=None, quat_order="wxyz", poses_are=None, frame_start=0,
                     frame_step=1, overwrite=False) -> ConvertJob:
    """The Job of ``vlrc-eval convert`` from its options (``source_format`` is ``--from``)."""
    return ConvertJob(fmt=source_format, src=Path(src), out=Path(out),
                      image_size=parse_size(image_size), preprocess=preprocess,
                      resolution=resolution,
                      quat_order=options.check_choice("--quat-order", quat_order,
                                                      ("wxyz", "xyzw")),
                      poses_are=options.check_choice("--poses-are", poses_are,
                                                     ("camera-to-world", "world-to-camera")),
                      frame_start=frame_start, frame_step=frame_step, overwrite=bool(overwrite))


def run(job: ConvertJob) -> Result:
    """Read ``job.src``, write the dump at ``job.out``; returns a summary Result."""
    job.validate()
    t0 = time.perf_counter()
    conv = converter(job.fmt).read(Path(job.src), quat_order=job.quat_order,
                                   poses_are=job.poses_are, frame_start=job.frame_start,
                                   frame_step=job.frame_step)
    recipe = job.preprocess or conv.recipe
    resolution = job.resolution or ("original" if job.image_size else "model")
    notes = list(conv.notes)
    pre = preprocess_for(recipe, job.image_size, conv.grid_size, job.src) if job.image_size \
        else None
    if resolution == "original":
        depth = lambda i: depth_to_original(conv.depth(i), pre)  # noqa: E731
        K = pre.intrinsics_to_original(conv.intrinsics)
        meta, size = None, pre.image_size
        notes.append(f"depth and K mapped from the {conv.grid_size[0]}x{conv.grid_size[1]} "
                     f"grid back to the {size[0]}x{size[1]} images ({recipe})")
    else:
        depth, K, size = conv.depth, conv.intrinsics, conv.grid_size
        meta = pre.meta() if pre is not None else None
        if pre is None and recipe != "none":
            notes.append(f"depth and K stay on the model's {size[0]}x{size[1]} grid and no "
                         f"meta.json is written: pass --image-size WxH to map them back to "
                         f"the images (or to record the {recipe} crop)")
        elif meta is not None:
            notes.append(f"depth and K stay on the {size[0]}x{size[1]} grid; meta.json "
                         f"records the {recipe} crop/resize")
    out = write_dump(job.out, conv.n, depth, conv.poses, K, conv.frames, meta, job.overwrite,
                     src=job.src)
    config = {"from": job.fmt, "preprocess": recipe, "resolution": resolution,
              "image_size": list(job.image_size) if job.image_size else None,
              "quat_order": job.quat_order if job.fmt in ("monst3r", "cut3r") else None,
              "poses_are": job.poses_are, "frame_start": job.frame_start,
              "frame_step": job.frame_step}
    metrics = {"n_frames": conv.n, "width": int(size[0]), "height": int(size[1]),
               "grid_width": int(conv.grid_size[0]), "grid_height": int(conv.grid_size[1])}
    return Result(command="convert", config=config,
                  inputs={"src": str(job.src), "out": str(out)}, metrics=metrics,
                  stats={"seconds": round(time.perf_counter() - t0, 3), "notes": notes,
                         "meta": meta})


COLUMNS = [Column("src", "source", "str"), Column("out", "dump", "str"),
           Column("n_frames", "frames", "int"), Column("grid", "model grid", "str"),
           Column("size", "written", "str")]


def summary_table(result: Result) -> tuple[list[dict], list[Column], str]:
    m = result.metrics
    row = {"src": result.inputs.get("src"), "out": result.inputs.get("out"),
           "n_frames": m.get("n_frames"), "grid": f"{m.get('grid_width')}x{m.get('grid_height')}",
           "size": f"{m.get('width')}x{m.get('height')}"}
    c = result.config
    title = (f"convert --from {c.get('from')} (preprocess {c.get('preprocess')}, resolution "
             f"{c.get('resolution')})")
    return [row], COLUMNS, title
