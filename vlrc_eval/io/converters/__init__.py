"""Importers: the files popular 3D models write -> a docs/design.md section 2 prediction dump.

One module per source format; each has ``read(src, **options) -> Converted`` (common.py),
``DESCRIPTION`` and ``DEFAULT_RECIPE`` (the preprocessing its loader runs, preprocess.py).
``writer.write_dump`` turns a Converted into the dump. docs/convert.md documents every
mapping with its source.
"""
from __future__ import annotations

import importlib
from types import ModuleType

from ...errors import ConfigError

FORMATS = {
    "vggt": "vlrc_eval.io.converters.vggt",
    "monst3r": "vlrc_eval.io.converters.monst3r",
    "cut3r": "vlrc_eval.io.converters.monst3r",
    "dust3r": "vlrc_eval.io.converters.dust3r",
    "mast3r": "vlrc_eval.io.converters.dust3r",
    "npy": "vlrc_eval.io.converters.npy",
}


def converter(name: str) -> ModuleType:
    """The converter module of format ``name``."""
    if name not in FORMATS:
        raise ConfigError(where=f"--from {name}", expected=f"one of {', '.join(FORMATS)}",
                          found=repr(name), fix="pick the model that wrote SRC")
    return importlib.import_module(FORMATS[name])
