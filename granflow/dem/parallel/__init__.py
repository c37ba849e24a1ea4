"""The parallel machinery of the DEM, beside its serial physics core.

Nothing here computes physics or imports it, and no physics module imports this package: the
step sequence (:mod:`granflow.dem.step`) is where the two meet, deciding which thread runs
which part of the core's phases. :mod:`.ranges` splits the disks into force ranges (from the
neighbour list's arrays); :mod:`.sync` holds the atomics, the spin barrier, the reductions and
the cycle counter; :mod:`.schedule` the meeting points of the step sequence ("forces done"
flags, the list build's status from thread 0); :mod:`.governor` chooses the thread count of
each chunk of a long run from measured speed.
"""
