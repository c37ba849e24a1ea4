"""Force ranges: the split of the disks between threads.

Contract: :func:`_set_ranges` splits the disks into ``frng.shape[0] - 1`` contiguous force
ranges of about equal cost and lists each range's *boundary disks*, those with an entry in a
row of an earlier range (their force sums are redone in :func:`granflow.dem.contact.
_complete_forces` once that range's forces are done). It depends on the neighbour list only,
so the range count can change between calls (one range per thread); the split never changes a
result, only which thread sums what.
"""

from granflow._numba import jit

#: relative cost of a list entry (force pass) and of a disk (force completion, kicks, drift)
#: (measured on the benchmark cell: 12.6 ns per entry, 8.8 ns per disk)
RANGE_ENTRY_COST = 4
RANGE_DISK_COST = 3
#: and of a boundary disk (its sums are redone from entries another thread wrote; measured:
#: the 114 boundary disks of the 2-thread split cost range 1 about 9 us per step)
RANGE_BOUNDARY_COST = 12


@jit
def _set_ranges(nf, rstart, nbi, tstart, tidx, frng, bnd, bstart):
    """Split the disks into force ranges (``frng``) of about equal cost and list each range's
    boundary disks (``bnd[bstart[r]:bstart[r+1]]``, increasing).

    Cost: ``RANGE_ENTRY_COST`` per list entry of the range's rows, ``RANGE_DISK_COST`` per disk
    (the wall disks, whose rows are empty, all in the last range) and ``RANGE_BOUNDARY_COST``
    per boundary disk: a first split gives the boundary disks, a second one moves their cost.
    """
    n = rstart.shape[0] - 1
    m = rstart[n]
    nr = frng.shape[0] - 1
    ce = RANGE_ENTRY_COST
    cd = RANGE_DISK_COST
    total = ce * m + cd * n
    for sweep in range(2):
        cb = RANGE_BOUNDARY_COST * sweep  # the first sweep finds the boundary disks
        grand = total + cb * bstart[nr]
        extra = 0  # boundary cost of the ranges before the split being placed
        frng[0] = 0
        i = 0
        for r in range(1, nr):
            extra += cb * (bstart[r] - bstart[r - 1])
            while i < nf and (ce * rstart[i] + cd * i + extra) * nr < r * grand:
                i += 1
            frng[r] = i
        frng[nr] = n
        nb = 0
        for r in range(nr):
            bstart[r] = nb
            for j in range(frng[r], frng[r + 1]):
                if tstart[j + 1] > tstart[j] and nbi[tidx[tstart[j]]] < frng[r]:
                    bnd[nb] = j
                    nb += 1
        bstart[nr] = nb
