"""Wall time of ``vlrc-eval pose`` against ``evo_ape`` + ``evo_rpe`` on KITTI 00 (4541 poses).

Both run as command-line tools (fresh processes, as a user runs them), side by side in the same
run, alternating, ``--repeat`` times; medians are compared. vlrc-eval computes ATE, RPE
translation and RPE rotation in one call; evo needs ``evo_ape`` plus one ``evo_rpe`` per pose
relation, so the ratio is given against evo_ape + evo_rpe (translation) and against
evo_ape + evo_rpe (translation) + evo_rpe (rotation). Every command uses Sim(3) alignment.

    python benchmarks/bench_pose.py [--fixtures ../shared/fixtures] [--repeat 5]
"""
from __future__ import annotations

import argparse
import shutil
import statistics
import subprocess
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def timed(cmd: list[str]) -> float:
    t0 = time.perf_counter()
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    return time.perf_counter() - t0


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--fixtures", type=Path, default=REPO.parent / "shared" / "fixtures")
    parser.add_argument("--repeat", type=int, default=5)
    args = parser.parse_args()
    gt = args.fixtures / "evo" / "KITTI_00_gt.txt"
    est = args.fixtures / "evo" / "KITTI_00_ORB.txt"
    if not gt.is_file():
        print(f"skipped: {gt} is absent", file=sys.stderr)
        return 0
    missing = [t for t in ("evo_ape", "evo_rpe") if shutil.which(t) is None]
    if missing:
        print(f"skipped: {', '.join(missing)} not installed (pip install evo)", file=sys.stderr)
        return 0
    vlrc = [sys.executable, "-m", "vlrc_eval", "pose", "--gt", str(gt), "--pred", str(est),
            "--align", "sim3", "-q"]
    ape = ["evo_ape", "kitti", str(gt), str(est), "-as", "--no_warnings"]
    rpe_t = ["evo_rpe", "kitti", str(gt), str(est), "-as", "-r", "trans_part", "-d", "1",
             "-u", "f", "--no_warnings"]
    rpe_r = [("angle_deg" if a == "trans_part" else a) for a in rpe_t]
    times: dict[str, list[float]] = {"vlrc": [], "ape": [], "rpe_t": [], "rpe_r": []}
    timed(vlrc)  # warm the file cache and the bytecode of both
    timed(ape)
    for _ in range(args.repeat):
        times["vlrc"].append(timed(vlrc))
        times["ape"].append(timed(ape))
        times["rpe_t"].append(timed(rpe_t))
        times["rpe_r"].append(timed(rpe_r))
    med = {k: statistics.median(v) for k, v in times.items()}
    evo2 = med["ape"] + med["rpe_t"]
    evo3 = evo2 + med["rpe_r"]
    print(f"KITTI 00 ({gt.name} vs {est.name}, 4541 poses), median of {args.repeat} runs")
    print(f"  vlrc-eval pose (ATE + RPE t + RPE r)  {med['vlrc']:.3f} s")
    print(f"  evo_ape -as                           {med['ape']:.3f} s")
    print(f"  evo_rpe -as -r trans_part             {med['rpe_t']:.3f} s")
    print(f"  evo_rpe -as -r angle_deg              {med['rpe_r']:.3f} s")
    print(f"  ratio evo_ape + evo_rpe / vlrc-eval:            {evo2 / med['vlrc']:.2f}x")
    print(f"  ratio evo_ape + 2 evo_rpe (t, r) / vlrc-eval:   {evo3 / med['vlrc']:.2f}x")
    return 0


if __name__ == "__main__":
    sys.exit(main())
