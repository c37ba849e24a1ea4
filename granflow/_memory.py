"""Memory a command may use: refuse, before any work, what cannot fit.

:func:`available_bytes` is the memory this process may still take: the smallest of the
kernel's ``MemAvailable`` (``/proc/meminfo``), the cgroup limit minus its current use
(``/sys/fs/cgroup/memory.max``, a SLURM job's limit) and the address-space limit
(``ulimit -v``); or, when set, the environment variable ``GRANFLOW_MAX_MEMORY_MB``, which
replaces them (to allow more on a machine whose limits are not visible, or to keep a command
smaller on a shared one). :func:`check_memory` raises :class:`MemoryEstimateError` when an
estimate exceeds it, naming the estimate, its parts and the limit.
"""

from __future__ import annotations

import os
import resource
from pathlib import Path

ENV = "GRANFLOW_MAX_MEMORY_MB"


class MemoryEstimateError(ValueError):
    """The memory a command needs (estimated from its parameters) exceeds what is available."""


def _read_int(path) -> int | None:
    try:
        text = Path(path).read_text().strip()
    except OSError:
        return None
    return int(text) if text.isdigit() else None


def available_bytes() -> tuple[int | None, str]:
    """Memory this process may still allocate, and where the figure comes from."""
    env = os.environ.get(ENV)
    if env:
        try:
            return int(float(env) * 2**20), f"{ENV} = {env}"
        except ValueError:
            raise MemoryEstimateError(
                f"environment variable {ENV} = {env!r}: expected a number of MiB"
            ) from None
    found = []
    try:
        for line in Path("/proc/meminfo").read_text().splitlines():
            if line.startswith("MemAvailable:"):
                found.append((int(line.split()[1]) * 1024, "MemAvailable of /proc/meminfo"))
    except (OSError, ValueError, IndexError):
        pass
    limit = _read_int("/sys/fs/cgroup/memory.max")
    used = _read_int("/sys/fs/cgroup/memory.current")
    if limit is not None:
        found.append((limit - (used or 0), "the cgroup limit memory.max"))
    soft, _hard = resource.getrlimit(resource.RLIMIT_AS)
    if soft != resource.RLIM_INFINITY:
        found.append((soft, "the address-space limit (ulimit -v)"))
    if not found:
        return None, "unknown"
    return min(found)


def gib(nbytes: float) -> str:
    return f"{nbytes / 2**30:.3g} GiB"


def check_memory(estimate: float, what: str, parts: dict | None = None) -> None:
    """Raise :class:`MemoryEstimateError` if ``estimate`` bytes exceed :func:`available_bytes`.

    ``what`` names the job (``"the run (N = 10000000)"``), ``parts`` maps a description to
    bytes, listed in the message.
    """
    avail, source = available_bytes()
    if avail is None or estimate <= avail:
        return
    detail = ""
    if parts:
        detail = " (" + ", ".join(f"{k} {gib(v)}" for k, v in parts.items()) + ")"
    raise MemoryEstimateError(
        f"{what} needs about {gib(estimate)} of memory{detail}, more than the {gib(avail)} "
        f"available ({source}); expected an estimate below that: make the job smaller, or set "
        f"{ENV} if more memory is really available"
    )
