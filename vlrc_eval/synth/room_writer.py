"""Write a synthetic room's benchmark files (docs/benchmarks.md "Files"): ground truth as the
ScanNet benchmark's text files (one id a vertex line) and predictions in each format the 3D
commands read."""
from __future__ import annotations

from pathlib import Path
from typing import Sequence

import numpy as np

from ..io.atomic import write_text


def write_ids(path: Path, ids: np.ndarray) -> Path:
    """One integer a line (the ScanNet benchmark's label / instance / mask files)."""
    return write_text(path, "".join(f"{int(v)}\n" for v in ids))


def write_instance_txt(folder: Path, scene: str, n_vertices: int, masks: Sequence[np.ndarray],
                       labels: np.ndarray, scores: np.ndarray) -> Path:
    """``folder/<scene>.txt`` with lines ``pred_mask/<scene>_<k>.txt label confidence`` and the
    0/1 mask files under ``folder/pred_mask/``."""
    folder = Path(folder)
    (folder / "pred_mask").mkdir(parents=True, exist_ok=True)
    lines = []
    for k, (v, lab, conf) in enumerate(zip(masks, labels, scores)):
        rel = f"pred_mask/{scene}_{k}.txt"
        mask = np.zeros(n_vertices, dtype=np.int64)
        mask[v] = 1
        write_ids(folder / rel, mask)
        lines.append(f"{rel} {int(lab)} {float(conf)!r}\n")
    return write_text(folder / f"{scene}.txt", "".join(lines))


def write_instance_npz(folder: Path, scene: str, n_vertices: int, masks: Sequence[np.ndarray],
                       scores: np.ndarray, labels: np.ndarray | None = None,
                       features: np.ndarray | None = None) -> Path:
    """``folder/<scene>.npz`` with ``masks`` (N, K) bool, ``scores`` and labels or features."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    m = np.zeros((n_vertices, len(masks)), dtype=bool)
    for k, v in enumerate(masks):
        m[v, k] = True
    extra = {"labels": labels} if labels is not None else {"features": features}
    path = folder / f"{scene}.npz"
    np.savez(path, masks=m, scores=np.asarray(scores, dtype=np.float64), **extra)
    return path
