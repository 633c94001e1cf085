"""Write a synthetic room's benchmark files (docs/benchmarks.md "Files"): ground truth as the
ScanNet benchmark's text files (one id a vertex line) and predictions in each format the 3D
commands read."""
from __future__ import annotations

from pathlib import Path
from typing import Sequence

import numpy as np

from ..io.atomic import write_text
from .writer import write_npz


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
    write_npz(path, {"masks": m, "scores": np.asarray(scores, dtype=np.float64), **extra})
    return path


def _write_vertex_ply(path: Path, xyz: np.ndarray, extra: dict[str, tuple[str, np.ndarray]],
                      triangles: np.ndarray | None = None) -> Path:
    """Binary little-endian PLY of vertices (x, y, z float, red/green/blue/alpha uchar and
    ``extra`` name -> (ply type, values)), as ScanNet's meshes store their vertices, and the
    faces ``triangles`` (T, 3) int (none when None)."""
    from ..io.atomic import write_bytes

    types = {"uchar": "u1", "ushort": "<u2", "float": "<f4"}
    fields = [("x", "<f4"), ("y", "<f4"), ("z", "<f4"), ("red", "u1"), ("green", "u1"),
              ("blue", "u1"), ("alpha", "u1")] + [(k, types[t]) for k, (t, _) in extra.items()]
    data = np.zeros(len(xyz), dtype=fields)
    data["x"], data["y"], data["z"] = xyz[:, 0], xyz[:, 1], xyz[:, 2]
    data["red"] = data["green"] = data["blue"] = 128
    data["alpha"] = 255
    for k, (_, v) in extra.items():
        data[k] = v
    names = {"<f4": "float", "u1": "uchar", "<u2": "ushort"}
    header = ["ply", "format binary_little_endian 1.0", "comment vlrc-eval synth --scene room",
              f"element vertex {len(xyz)}"] + [f"property {names[t]} {n}" for n, t in fields]
    faces = np.zeros(0 if triangles is None else len(triangles),
                     dtype=[("n", "u1"), ("v", "<i4", (3,))])
    if triangles is not None:
        faces["n"], faces["v"] = 3, triangles
    header += [f"element face {len(faces)}", "property list uchar int vertex_indices",
               "end_header"]
    return write_bytes(path, ("\n".join(header) + "\n").encode("ascii") + data.tobytes()
                       + faces.tobytes())


def write_scannet_scene(scans: Path, scene: str, xyz: np.ndarray, labels: np.ndarray,
                        instances: np.ndarray, category: dict[int, str],
                        nyu40: dict[int, int], segment_size: int = 40,
                        triangles: np.ndarray | None = None) -> Path:
    """``scans/<scene>/`` in ScanNet's layout: ``<scene>_vh_clean_2.ply``,
    ``<scene>_vh_clean_2.labels.ply`` (NYU40 ``label`` per vertex), the segments json (each
    object's vertices cut into segments of ``segment_size``) and the aggregation json (one
    group per distinct ``instances`` value, in ascending order, ``objectId`` from 0, ``label``
    the raw category ``category[label id]``).

    labels: (N,) int64 ScanNet category ids (0 = unannotated). instances: (N,) int64, 0 =
    unannotated. nyu40: category id -> NYU40 id. triangles: (T, 3) faces of the mesh
    (``_vh_clean_2.ply`` only), or None for vertices alone.
    """
    import json

    from ..io.atomic import write_text
    from ..io.scannet_scene import AGGREGATION, LABELS_PLY, MESH_PLY, SEGS

    folder = Path(scans) / scene
    folder.mkdir(parents=True, exist_ok=True)
    seg = np.zeros(len(labels), dtype=np.int64)
    groups, next_seg = [], 0
    for value in np.unique(instances):
        verts = np.flatnonzero(instances == value)
        chunks = [verts[i:i + segment_size] for i in range(0, len(verts), segment_size)]
        ids = list(range(next_seg, next_seg + len(chunks)))
        for s, c in zip(ids, chunks):
            seg[c] = s
        next_seg += len(chunks)
        if value != 0:
            lab = int(labels[verts[0]])
            groups.append({"id": len(groups), "objectId": len(groups), "segments": ids,
                           "label": category[lab]})
    write_text(folder / f"{scene}{SEGS}",
               json.dumps({"sceneId": scene, "segIndices": seg.tolist()}))
    write_text(folder / f"{scene}{AGGREGATION}",
               json.dumps({"sceneId": scene, "segGroups": groups}))
    nyu = np.array([nyu40.get(int(v), 0) if v else 0 for v in labels], dtype=np.uint16)
    _write_vertex_ply(folder / f"{scene}{MESH_PLY}", xyz, {}, triangles)
    _write_vertex_ply(folder / f"{scene}{LABELS_PLY}", xyz, {"label": ("ushort", nyu)})
    return folder


def write_label_map(path: Path, category: dict[int, str], nyu40: dict[int, int]) -> Path:
    """A ``scannetv2-labels.combined.tsv`` with the columns the readers use (id,
    raw_category, category, count, nyu40id)."""
    from ..io.atomic import write_text

    rows = ["id\traw_category\tcategory\tcount\tnyu40id"]
    rows += [f"{i}\t{name}\t{name}\t1\t{nyu40.get(i, 0)}" for i, name in sorted(category.items())]
    return write_text(path, "\n".join(rows) + "\n")


def write_mesh_ply(path: Path, xyz: np.ndarray, triangles: np.ndarray) -> Path:
    """A binary little-endian triangle mesh PLY (vertices as :func:`write_scannet_scene`
    writes them, then the faces): the Replica layout's ``<scene>_mesh.ply``."""
    return _write_vertex_ply(Path(path), xyz, {}, triangles)
