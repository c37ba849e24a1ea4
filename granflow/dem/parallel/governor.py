"""Thread count of a long run, chosen chunk by chunk from measured speed.

Contract: :class:`ThreadGovernor` is told the wall time of every chunk of steps the run loop
advances (:meth:`ThreadGovernor.record`) and answers the thread count of the next chunk
(:meth:`ThreadGovernor.next_threads`): the configured count, or 1 when 1 thread has been
measured faster. The trajectory does not depend on the thread count (the kernels sum every
force in the same order for any count, tested bit for bit), so switching changes only the
speed, never a result.

Why: a 2-thread step runs in lock step, so it goes at the pace of the slower core. When
another program keeps one core busy, 2 threads run 2-3x slower than 1 (measured: 519 against
210 us per step of the benchmark cell). The governor notices a sudden slowdown at once, and
otherwise re-checks the other count at growing intervals, so that on an idle machine the
checks cost well below 1 % of the run.

Policy, with ``n`` the configured count (nothing to choose when ``n == 1``):

- The first chunk at each count is not used (it includes numba's compilation or cache load),
  nor a chunk shorter than ``MIN_SECONDS`` (the last one before a phase ends can be a few
  steps, where the call's fixed cost would look like a slowdown).
- A *check* runs one chunk at the other count. It happens after ``interval`` chunks at the
  current count (the first one after ``WINDOW + 1`` chunks: a core may be busy from the start),
  or at once when a chunk's per-step time exceeds ``SLOWDOWN`` times the median of the
  previous ``WINDOW`` chunks at that count.
- After a check, the faster count is kept: the other count wins when its per-step time is
  below ``1 - MARGIN`` times the current count's recent median. A switch resets ``interval``
  to ``MIN_INTERVAL`` chunks; a check that keeps the current count doubles it, up to
  ``MAX_INTERVAL``.
"""

from __future__ import annotations

import statistics
from collections import deque

#: chunks whose median is the current count's recent per-step time
WINDOW = 3
#: a chunk this much slower than that median triggers a check at once
SLOWDOWN = 1.5
#: the other count must be this much faster to take over
MARGIN = 0.05
#: chunks between checks: first, and the cap of the doubling (the run loop's chunks are
#: ~0.3 s, so 20 to 400 chunks is ~6 s to ~2 min)
MIN_INTERVAL = 20
MAX_INTERVAL = 400
#: chunks shorter than this (s) are counted but not used as a speed
MIN_SECONDS = 0.05


class ThreadGovernor:
    """Chooses between ``threads`` and 1 thread for each chunk of a run (module docstring).

    Parameters
    ----------
    threads : int
        The configured thread count (>= 1).
    """

    def __init__(self, threads: int):
        if int(threads) < 1:
            raise ValueError(f"threads must be >= 1, got {threads}")
        self.configured = int(threads)
        self.current = self.configured
        self.interval = WINDOW + 1  # the first check early: the core may be busy from the start
        self.since_check = 0
        self.check_due = False
        self.switches = 0
        self.checks = 0
        self.steps = {}
        self._warm = set()
        self._recent = {}

    @property
    def active(self) -> bool:
        """Whether there is a choice to make (configured count above 1)."""
        return self.configured > 1

    def other(self) -> int:
        return 1 if self.current != 1 else self.configured

    def next_threads(self) -> int:
        """Thread count of the next chunk."""
        if not self.active:
            return self.configured
        if self.check_due or self.since_check >= self.interval:
            return self.other()
        return self.current

    def record(self, threads: int, steps: int, seconds: float) -> None:
        """Wall time of a chunk of ``steps`` steps just run on ``threads`` threads."""
        threads, steps = int(threads), int(steps)
        self.steps[threads] = self.steps.get(threads, 0) + steps
        if not self.active or steps <= 0 or seconds < MIN_SECONDS:
            return
        per_step = seconds / steps
        if threads not in self._warm:  # compilation or cache load: not a speed
            self._warm.add(threads)
            return
        recent = self._recent.setdefault(threads, deque(maxlen=WINDOW))
        if threads == self.current:
            if len(recent) == WINDOW and per_step > SLOWDOWN * statistics.median(recent):
                self.check_due = True
            recent.append(per_step)
            self.since_check += 1
            return
        # a check: the other count against the current one's recent median
        recent.append(per_step)
        self.checks += 1
        self.check_due = False
        self.since_check = 0
        mine = self._recent.get(self.current)
        if mine and per_step < (1.0 - MARGIN) * statistics.median(mine):
            self.current = threads
            self.switches += 1
            self.interval = MIN_INTERVAL
            self._recent[self.current] = deque([per_step], maxlen=WINDOW)
        else:
            self.interval = min(2 * self.interval, MAX_INTERVAL)

    def summary(self) -> dict:
        """What run.json records: configured count, steps per count, checks and switches."""
        return {
            "configured": self.configured,
            "steps": {str(k): v for k, v in sorted(self.steps.items())},
            "checks": self.checks,
            "switches": self.switches,
        }
