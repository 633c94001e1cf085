"""Declarative protocol presets: ``protocols/<command>.toml`` shipped as ``vlrc_eval.presets``.

Each TOML file holds one table per preset, e.g. ``[kitti]`` in ``depth.toml``, with the
settings plus ``description`` and ``source`` (where the protocol comes from).
"""
from __future__ import annotations

import sys
from functools import lru_cache
from importlib import resources

from ...errors import ConfigError

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

DOC_KEYS = ("description", "source")


@lru_cache(maxsize=None)
def load_presets(command: str) -> dict[str, dict]:
    """All presets of ``command`` (file ``<command>.toml``), name -> table."""
    try:
        text = resources.files("vlrc_eval.presets").joinpath(f"{command}.toml").read_text(
            encoding="utf-8")
    except (FileNotFoundError, ModuleNotFoundError):
        return {}
    return tomllib.loads(text)


def preset_settings(command: str, name: str) -> dict:
    """The settings of preset ``name`` (without its description/source)."""
    presets = load_presets(command)
    if name not in presets:
        raise ConfigError(where=f"--preset {name}",
                          expected=f"one of {', '.join(sorted(presets)) or '(none)'}",
                          found=repr(name), fix="pick a listed preset or pass the flags yourself")
    return {k: v for k, v in presets[name].items() if k not in DOC_KEYS}
