"""Command name -> protocol module: the mergeable protocols (``merge``, ``compare``) and every
command with a Job (``job_from_options`` and ``run(Job) -> Result``; the Python API)."""
from __future__ import annotations

import importlib
from types import ModuleType

from ...errors import ConfigError, IncompatibleStateError

PROTOCOLS = {
    "depth": "vlrc_eval.protocols.depth",
    "pose": "vlrc_eval.protocols.pose",
    "intrinsics": "vlrc_eval.protocols.intrinsics",
    "kitti-seg": "vlrc_eval.protocols.kitti_seg",
    "consistency": "vlrc_eval.protocols.consistency",
    "label-agreement": "vlrc_eval.protocols.label_agreement",
    "seg3d": "vlrc_eval.protocols.seg3d",
    "inst3d": "vlrc_eval.protocols.inst3d",
    "pointmap": "vlrc_eval.protocols.pointmap",
    "scannet-seg": "vlrc_eval.protocols.scannet_seg",
}


def protocol_module(command: str) -> ModuleType:
    if command not in PROTOCOLS:
        raise IncompatibleStateError(expected=f"a result of {', '.join(PROTOCOLS)}",
                                     found=f"'{command}'", fix="merge evaluation results only")
    try:
        return importlib.import_module(PROTOCOLS[command])
    except ModuleNotFoundError:
        raise IncompatibleStateError(expected="a command this version knows",
                                     found=f"'{command}'", fix="upgrade vlrc-eval") from None


# every command whose protocol module has job_from_options(...) -> Job and run(Job) -> Result
JOB_COMMANDS = {
    **PROTOCOLS,
    "check": "vlrc_eval.protocols.check",
    "query": "vlrc_eval.protocols.query",
    "convert": "vlrc_eval.protocols.convert",
    "synth": "vlrc_eval.protocols.synth",
    "merge": "vlrc_eval.protocols.merge",
}


def job_module(command: str, where: str) -> ModuleType:
    """The protocol module of ``command`` (it builds the command's Job and runs it)."""
    if command not in JOB_COMMANDS:
        raise ConfigError(where=where, expected=f"a command with a result, one of "
                          f"{', '.join(sorted(JOB_COMMANDS))}", found=repr(command),
                          fix="pick a listed command")
    try:
        return importlib.import_module(JOB_COMMANDS[command])
    except ModuleNotFoundError as exc:
        if exc.name != JOB_COMMANDS[command]:
            raise
        raise ConfigError(where=where, expected="a command this installation has",
                          found=f"no '{command}' command", fix="upgrade vlrc-eval") from None
