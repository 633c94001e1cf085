"""Peak memory of the benchmark's own process, for the memory benchmarks."""
from __future__ import annotations

from pathlib import Path


def peak_rss_mib() -> float:
    """This process's peak resident memory in MiB: VmHWM of /proc/self/status, the
    high-water mark of its own address space (getrusage's ru_maxrss would include the
    parent's peak from before the exec). NaN where /proc is not there."""
    status = Path("/proc/self/status")
    if status.is_file():
        for line in status.read_text().splitlines():
            if line.startswith("VmHWM:"):
                return int(line.split()[1]) / 1024
    return float("nan")
