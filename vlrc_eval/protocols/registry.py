"""Command name -> protocol module (for ``merge`` and ``compare``)."""
from __future__ import annotations

import importlib
from types import ModuleType

from ..errors import IncompatibleStateError

PROTOCOLS = {
    "depth": "vlrc_eval.protocols.depth",
    "pose": "vlrc_eval.protocols.pose",
    "intrinsics": "vlrc_eval.protocols.intrinsics",
    "kitti-seg": "vlrc_eval.protocols.kitti_seg",
    "consistency": "vlrc_eval.protocols.consistency",
    "label-agreement": "vlrc_eval.protocols.label_agreement",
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
