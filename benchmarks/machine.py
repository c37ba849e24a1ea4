"""Load of the shared benchmark machine: busy and steal time from /proc/stat, CPU model, load.

The machines of this project are shared 2-core VMs; every benchmark prints, beside its
figures, how much of the cores other processes (``others``) and other guests (``steal``) took
while it measured. Imported by the benchmark scripts (not a script itself).
"""

from __future__ import annotations

import os
from pathlib import Path

CLK_TCK = os.sysconf("SC_CLK_TCK")
NCPU = os.cpu_count() or 1


def cpu_busy_seconds() -> float:
    """Busy CPU seconds of the whole machine since boot (all cores, from /proc/stat)."""
    try:
        fields = Path("/proc/stat").read_text().splitlines()[0].split()
    except OSError:
        return float("nan")
    return cpu_busy_from_fields(fields)


def cpu_steal_seconds() -> float:
    """CPU seconds the hypervisor gave to other guests since boot (``steal``, /proc/stat)."""
    try:
        fields = Path("/proc/stat").read_text().splitlines()[0].split()
    except OSError:
        return float("nan")
    return int(fields[8]) / CLK_TCK


def cpu_busy_from_fields(fields) -> float:
    user, nice, system, idle, iowait, irq, softirq, steal = (int(v) for v in fields[1:9])
    return (user + nice + system + irq + softirq + steal) / CLK_TCK


def others_fraction(busy: float, own: float, wall: float) -> float:
    """Share of the machine's cores used by other processes during ``wall`` seconds."""
    if not wall > 0:
        return float("nan")
    return max(0.0, (busy - own) / (NCPU * wall))


def cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return "unknown CPU"


def load_average() -> str:
    try:
        return " ".join(f"{x:.2f}" for x in os.getloadavg())
    except OSError:
        return "n/a"


def own_cpu_seconds() -> float:
    """CPU seconds (user + system) of this process so far."""
    t = os.times()
    return t.user + t.system
