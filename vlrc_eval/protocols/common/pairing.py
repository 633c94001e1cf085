"""One rule for which sequences an evaluation counts, for every command (pose, intrinsics,
depth, kitti-seg; docs/reproducibility.md "Which sequences count").

- The ground truth decides: every GT sequence counts, and each needs a prediction of the
  same name; a GT sequence without one is an error (a method that dumps only its good
  sequences does not get a better mean), unless ``--sequences`` narrows the set.
- A prediction without a GT sequence is not scored (it is listed in ``inputs.unscored``).
- One GT sequence against one prediction is one pair, named after the GT.
- One GT sequence against several predictions is an error unless ``--gt-for-all`` says the
  one GT is meant for every prediction (e.g. one camera's intrinsics for every sequence).
"""
from __future__ import annotations

from pathlib import Path
from typing import Sequence, TypeVar

from ...errors import ConfigError, FileFormatError

T = TypeVar("T")
U = TypeVar("U")


def pair_sequences(gt: dict[str, T], pred: dict[str, U], gt_path: Path, pred_path: Path,
                   sequences: Sequence[str] | None = None, gt_for_all: bool = False,
                   gt_single: bool | None = None, pred_single: bool | None = None
                   ) -> tuple[list[tuple[str, T, U]], list[str]]:
    """Pair GT and prediction sequences by the module's rule.

    gt, pred: sequence name -> whatever the command reads (a path, a DepthSequence, ...).
    gt_single / pred_single: whether the path was one sequence itself (a file or one folder,
    named after it) rather than a folder of sequences (default: one entry).
    Returns ([(name, gt, pred)] in GT order, unscored prediction names).
    """
    gt_single = len(gt) == 1 if gt_single is None else gt_single
    pred_single = len(pred) == 1 if pred_single is None else pred_single
    if len(gt) == 1 and len(pred) == 1 and (gt_single or pred_single) and not gt_for_all:
        (g_name, g), (p_name, p) = next(iter(gt.items())), next(iter(pred.items()))
        if sequences is not None and g_name not in sequences and p_name not in sequences:
            _unknown(sequences, {g_name}, gt_path)
        return [(g_name, g, p)], []
    if gt_single:
        (g_name, g), = gt.items()
        if not gt_for_all:
            raise ConfigError(where=gt_path, expected="one ground truth per predicted sequence",
                              found=f"one ground-truth sequence ({g_name}) for "
                              f"{len(pred)} predicted sequences",
                              fix="pass --gt-for-all if this ground truth is meant for every "
                              "sequence, or a folder of ground truths named by sequence")
        _unknown(sequences, set(pred), pred_path)
        return [(n, g, pred[n]) for n in pred if sequences is None or n in sequences], []
    if gt_for_all:
        raise ConfigError(where="--gt-for-all", expected="one ground-truth sequence",
                          found=f"{len(gt)} ({', '.join(list(gt)[:4])})",
                          fix="drop --gt-for-all: sequences are paired by name")
    _unknown(sequences, set(gt), gt_path)
    names = [n for n in gt if sequences is None or n in sequences]
    missing = [n for n in names if n not in pred]
    if missing:
        raise FileFormatError(where=pred_path, expected=f"a prediction for every ground-truth "
                              f"sequence ({', '.join(names[:6])}"
                              f"{' ...' if len(names) > 6 else ''})",
                              found=f"none for {', '.join(missing[:6])}"
                              f"{' ...' if len(missing) > 6 else ''}",
                              fix="predict every sequence, or pass --sequences to evaluate "
                              "only some (the result records which)")
    unscored = [n for n in pred if n not in names]
    return [(n, gt[n], pred[n]) for n in names], unscored


def _unknown(sequences: Sequence[str] | None, known: set, where: Path) -> None:
    if sequences is None:
        return
    unknown = [s for s in sequences if s not in known]
    if unknown:
        raise ConfigError(where="--sequences", expected=f"sequences of {where}",
                          found=f"{', '.join(unknown[:6])} (known: "
                          f"{', '.join(sorted(known)[:8]) or 'none'})",
                          fix="list sequences the ground truth has")
