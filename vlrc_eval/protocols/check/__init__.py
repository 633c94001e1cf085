"""``vlrc-eval check``: the dump doctor. Validates a prediction dump, then tests the classic
convention mistakes by scoring the alternatives with the consistency scores.

1. Structure (no dataset needed): the dump reads; depth maps on one grid, finite, with valid
   pixels; poses are (N, 4, 4) rigid transforms (bottom row 0 0 0 1, rotation blocks with
   R^T R = I and det +1: not transposed, not Sim(3), not reflections); intrinsics in pixels,
   positive focal lengths, a principal point near the middle of the depth grid (else they are
   for another resolution, or normalised), a plausible field of view.
2. Dataset (``--kitti``): the sequence exists, the dumped frames are frames of it, the depth
   grid has the images' aspect ratio (or a ``meta.json`` crop).
3. Conventions: on a few frame pairs spread over the sequence, the consistency of the dump as
   written -- photometric on the ``--kitti`` images (a ``--model`` adds the feature score), or
   without images the depth agreement between views -- is compared with that of each single
   fix -- poses inverted (world-to-camera given), OpenGL camera axes (y up, z back), depth
   inverted (disparity / inverse depth given), intrinsics scaled by 2 or 1/2 (another
   resolution), de-normalised, or scaled from the image to the depth grid. Each is scored at
   its best depth scale (a log search: scale is free in disparity, and a uniform
   depth/translation scale leaves the warp unchanged). A fix that lowers the score by more
   than ``margin`` is applied and the search repeats (so two mistakes at once are found); the
   fixes applied are the findings.

Every finding has a severity (``error`` makes the dump unusable: exit code 1), a code, a
one-line message and the one-line fix.

This package's ``__init__`` is the protocol (the Job, the run over sequences, the result and
its table); steps 1 and 2 live in ``check/structure.py``, step 3 in ``check/conventions.py``,
the ``Finding`` in ``check/findings.py``.
"""
from __future__ import annotations

import math
import time
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path

from ...errors import ConfigError
from ...io.tables import Column
from ...metrics import consistency as cm
from ...schema import Result
from .conventions import MAX_GRID_PIXELS, PairData, search_conventions, spread_pairs
from .findings import Finding
from .structure import (inspect_dataset, inspect_depth, inspect_intrinsics, inspect_poses,
                              read_or_finding)
from ..common.provenance import list_record


@dataclass(frozen=True)
class CheckConfig:
    """test_pairs: frame pairs per sequence for the convention tests; gap: their frame
    distance; margin: how much lower (relative) a fix's score must be to count as a finding;
    max_frames: depth maps inspected per sequence (evenly spread; 0 = all)."""

    test_pairs: int = 6
    gap: int = 1
    margin: float = 0.15
    max_frames: int = 200
    conventions: bool = True

    def validate(self) -> None:
        if self.test_pairs < 1:
            raise ConfigError(where="--test-pairs", expected="at least 1 pair",
                              found=str(self.test_pairs), fix="pass --test-pairs 6")
        if self.gap < 1:
            raise ConfigError(where="--gap", expected="a frame gap of at least 1",
                              found=str(self.gap), fix="pass --gap 1")
        if not 0.0 < self.margin < 1.0:
            raise ConfigError(where="--margin", expected="a relative margin in (0, 1)",
                              found=str(self.margin), fix="pass --margin 0.15")


@dataclass(frozen=True)
class CheckJob:
    pred: Path
    kitti: Path | None = None
    sequences: tuple[str, ...] | None = None
    model: Path | None = None
    cache: Path | None = None
    device: str = "cpu"
    config: CheckConfig = field(default_factory=CheckConfig)


def job_from_options(pred, *, kitti=None, sequences=None, model=None, cache=None, device="cpu",
                     test_pairs=6, gap=1, margin=0.15, max_frames=200,
                     no_conventions=False) -> CheckJob:
    """The Job of ``vlrc-eval check`` from its options (plain values)."""
    from ..common.options import as_path, check_choice, parse_sequences

    config = CheckConfig(test_pairs=test_pairs, gap=gap, margin=margin, max_frames=max_frames,
                         conventions=not no_conventions)
    config.validate()
    return CheckJob(pred=Path(pred), kitti=as_path(kitti), sequences=parse_sequences(sequences),
                    model=as_path(model), cache=as_path(cache),
                    device=check_choice("--device", device, ("cpu", "cuda")), config=config)


# --- the run -------------------------------------------------------------------------------------
def check_sequence(name: str, path: Path, job: CheckJob, feature_fn=None) -> tuple[list, dict]:
    """Findings and convention scores of one sequence."""
    from ...io.dumps import PredictionDump
    from ..consistency import FrameSource

    config = job.config
    findings: list[Finding] = []
    dump = read_or_finding(findings, name, "dump", lambda: PredictionDump.open(path, name))
    if dump is None:
        return findings, {}
    grid = inspect_depth(dump, findings, name, config.max_frames)
    poses = read_or_finding(findings, name, "poses", lambda: dump.poses)
    K = read_or_finding(findings, name, "intrinsics", lambda: dump.intrinsics)
    if poses is not None and grid is not None and poses.shape[0] != len(dump):
        findings.append(Finding("error", "poses-count", f"{poses.shape[0]} poses for "
                                f"{len(dump)} frames", "write one pose per frame", name))
        poses = None
    poses_ok = poses is not None and inspect_poses(poses, findings, name)
    K_ok = K is not None and grid is not None and inspect_intrinsics(K, grid, findings, name)
    looks_normalised = any(f.code == "intrinsics-normalised" for f in findings)
    paths = None
    if job.kitti is not None and grid is not None:
        paths = inspect_dataset(dump, job.kitti, grid, findings, name)
    if job.kitti is None and config.conventions:
        findings.append(Finding("info", "conventions-depth-only", "no images: conventions "
                                "tested with the depth agreement between views only",
                                "pass --kitti ROOT to test them on the images (photometric)",
                                name))
    usable_K = K_ok or looks_normalised or any(f.code == "intrinsics-resolution"
                                               for f in findings)
    if not (config.conventions and (paths or job.kitti is None) and poses_ok and usable_K
            and grid):
        return findings, {}
    geometric = job.kitti is None
    source = FrameSource(dump, paths, feature_fn=feature_fn)
    to_grid = None if source.to_depth.is_identity else source.to_depth
    plan = spread_pairs(len(dump), config.test_pairs, config.gap)
    if not plan:
        findings.append(Finding("warning", "conventions-untested", f"fewer than {config.gap + 1}"
                                " frames: no pair to test conventions", None, name))
        return findings, {}
    stride = max(1, math.ceil(math.sqrt(grid[0] * grid[1] / MAX_GRID_PIXELS)))
    pairs = [PairData(source.geometry(t), source.geometry(s),
                      cm.prepare_target(source.geometry(t), stride, source.image(t),
                                        source.features(t)),
                      source.image(s), source.features(s)) for t, s in plan]
    new: list[Finding] = []
    tried = search_conventions(pairs, config.margin, to_grid, looks_normalised, name, new,
                               geometric)
    for f in new:  # a structural finding confirmed by the scores keeps one line
        same = next((g for g in findings if g.code == f.code and g.severity == f.severity), None)
        if same is not None:
            findings[findings.index(same)] = replace(same, message=f"{same.message}; {f.message}")
        else:
            findings.append(f)
    return findings, {"pairs": [list(p) for p in plan], "stride": stride, "hypotheses": tried}


def run(job: CheckJob, feature_fn=None) -> Result:
    """Check every sequence of ``job.pred`` (or ``job.sequences``)."""
    from ...io.dumps import list_sequences
    from ..consistency import model_feature_fn

    t0 = time.perf_counter()
    job.config.validate()
    model_sha = None
    if job.model is not None and feature_fn is None:
        from ..common.cache_dir import default_cache_dir

        feature_fn, model_sha = model_feature_fn(job.model, job.cache or default_cache_dir(),
                                                 job.device)
    findings: list[Finding] = []
    per_sequence: dict = {}
    dumps = read_or_finding(findings, None, "dump", lambda: list_sequences(job.pred)) or {}
    names = list(job.sequences) if job.sequences else sorted(dumps)
    for name in names:
        if name not in dumps:
            findings.append(Finding("error", "sequence-missing", f"no dump of sequence {name} "
                                    f"(found {', '.join(sorted(dumps)) or 'none'})",
                                    f"write {name}.npz or {name}/ under the dump folder", name))
            continue
        seq_findings, tests = check_sequence(name, dumps[name], job, feature_fn)
        findings += seq_findings
        per_sequence[name] = {"findings": [f.to_dict() for f in seq_findings], **tests}
    loose = [f for f in findings if f.sequence is None or f.sequence not in per_sequence]
    if loose:
        per_sequence["*"] = {"findings": [f.to_dict() for f in loose]}
    errors = sum(f.severity == "error" for f in findings)
    warnings = sum(f.severity == "warning" for f in findings)
    metrics = {"usable": errors == 0, "n_errors": errors, "n_warnings": warnings,
               "n_sequences": len(names)}
    config = {**asdict(job.config), "model_sha256": model_sha}
    inputs = {"pred": str(job.pred), "kitti": None if job.kitti is None else str(job.kitti),
              "model": None if job.model is None else str(job.model), "model_sha256": model_sha,
              **list_record("sequences", names)}
    return Result(command="check", config=config, inputs=inputs, metrics=metrics,
                  per_sequence=per_sequence,
                  stats={"seconds": round(time.perf_counter() - t0, 3)})


def findings_of(result: Result) -> list[Finding]:
    """Every finding of a check result, sequence by sequence."""
    return [Finding(**f) for seq in result.per_sequence.values() for f in seq["findings"]]


COLUMNS = [Column("sequence", "sequence", "str"), Column("severity", "severity", "str"),
           Column("code", "check", "str"), Column("message", "finding", "str", wrap=58),
           Column("fix", "fix", "str", wrap=44)]  # a terminal row stays under 150 characters


def summary_table(result: Result) -> tuple[list[dict], list[Column], str]:
    rows = [{**f.to_dict(), "message": f.text(), "sequence": f.sequence or "-",
             "fix": f.fix or ""} for f in findings_of(result)]
    m = result.metrics
    verdict = "usable" if m.get("usable") else "NOT usable"
    title = f"check: {verdict} ({m.get('n_errors')} errors, {m.get('n_warnings')} warnings)"
    return rows, COLUMNS, title
