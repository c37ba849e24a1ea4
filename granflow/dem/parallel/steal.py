"""Block stealing in the force pass of the one-region driver.

Contract: inside one parallel region (:mod:`granflow.dem.parallel.region`), each thread
computes the forces of its own force range with :func:`_owner_forces`, block by block of
``PAIR_BLOCK`` list entries taken from the front of the range's *claim word*; a thread that
waits for that range (:func:`_wait_for_earlier`) or is done before the step's barrier
(:func:`_help_later`) takes blocks from the back (:func:`_steal`; not with ``sw.steal``
False): contact law only
(:func:`granflow.dem.contact._law_block`), then the block's flag. The owner adds the stolen
blocks' forces after its own, in order, so every disk receives its entries in increasing
``k``: the sums are bit-identical to the owner doing every block itself. Nothing here computes
physics; it only decides which thread runs which block of the contact law.

The claim word of range ``r`` is ``red[r * RED_STRIDE + R_CLAIM]``: blocks ``[front, back)``
not yet taken, tagged with the step (a thief never takes a block of another step's word);
``bdone[r * maxb + b]`` is the step whose block ``b`` a thief has finished.
"""

import numpy as np

from granflow._numba import jit
from granflow.dem.contact import PAIR_BLOCK, _law_block, _scatter_block, _zero_forces
from granflow.dem.parallel.sync import (
    R_CLAIM,
    R_FLAG,
    RED_STRIDE,
    _atomic_load,
    _atomic_store,
    _compare_and_swap,
    _cpu_relax,
    _publish,
    _wait_for,
)

CLAIM_BITS = 20
CLAIM_MASK = (1 << CLAIM_BITS) - 1
TAG_SHIFT = 2 * CLAIM_BITS
TAG_MASK = (1 << 23) - 1


@jit(inline="always")
def _claim_word(step, front, back):
    return ((step & TAG_MASK) << TAG_SHIFT) | (back << CLAIM_BITS) | front


@jit
def _owner_forces(r, nth, step, d, par, nl, rg, sw, init):
    """Forces of force range ``r`` by its owner thread (as
    :func:`granflow.dem.contact._range_forces`, with claims), then its "forces done" flag.
    ``init``: open the claim word for ``step`` with every block (False only in tests that take
    blocks before the owner starts). Returns the overlaps above the limit in its blocks."""
    P = d.P
    F = d.F
    nbi = nl.nbi
    nbr = nl.nbr
    EH = nl.EH
    PF = nl.PF
    red = sw.red
    bdone = sw.bdone
    widx = r * RED_STRIDE + R_CLAIM
    boff = r * (bdone.shape[0] // nth)
    i0 = rg.frng[r]
    i1 = rg.frng[r + 1]
    _zero_forces(i0, i1, F)
    e0 = nl.rstart[i0]
    e1 = nl.rstart[i1]
    nb = PAIR_BLOCK
    nblk = (e1 - e0 + nb - 1) // nb
    if init:
        _atomic_store(red, widx, _claim_word(step, 0, nblk))
    buf = np.empty((7, nb))
    nbad = 0
    own = 0
    while True:
        v = _atomic_load(red, widx)
        front = v & CLAIM_MASK
        if front >= (v >> CLAIM_BITS) & CLAIM_MASK:
            break
        if not _compare_and_swap(red, widx, v, v + 1):
            continue
        own = front + 1
        b0 = e0 + front * nb
        b1 = min(b0 + nb, e1)
        nbad += _law_block(b0, b1, P, par, nbi, nbr, EH, PF, buf)
        _scatter_block(b0, b1, i1, F, nbi, nbr, PF)
    for blk in range(own, nblk):  # stolen: computed elsewhere, added here in order
        _wait_for(bdone, boff + blk, step)
        b0 = e0 + blk * nb
        _scatter_block(b0, min(b0 + nb, e1), i1, F, nbi, nbr, PF)
    _publish(red, r * RED_STRIDE + R_FLAG, step)
    return nbad


@jit
def _steal(r, nth, step, d, par, nl, rg, sw):
    """Take blocks of force range ``r`` from the back of its claim word while there are any:
    contact law only (``PF``, ``EH``), then the block's flag. Returns (blocks taken, overlaps
    above the limit)."""
    red = sw.red
    bdone = sw.bdone
    widx = r * RED_STRIDE + R_CLAIM
    boff = r * (bdone.shape[0] // nth)
    v = _atomic_load(red, widx)
    if (v >> TAG_SHIFT) != (step & TAG_MASK) or (v & CLAIM_MASK) >= (v >> CLAIM_BITS) & CLAIM_MASK:
        return 0, 0
    e0 = nl.rstart[rg.frng[r]]
    e1 = nl.rstart[rg.frng[r + 1]]
    nb = PAIR_BLOCK
    buf = np.empty((7, nb))
    taken = 0
    nbad = 0
    while True:
        v = _atomic_load(red, widx)
        back = (v >> CLAIM_BITS) & CLAIM_MASK
        if (v >> TAG_SHIFT) != (step & TAG_MASK) or (v & CLAIM_MASK) >= back:
            break
        if not _compare_and_swap(red, widx, v, v - (1 << CLAIM_BITS)):
            continue
        blk = back - 1
        b0 = e0 + blk * nb
        nbad += _law_block(b0, min(b0 + nb, e1), d.P, par, nl.nbi, nl.nbr, nl.EH, nl.PF, buf)
        _publish(bdone, boff + blk, step)
        taken += 1
    return taken, nbad


@jit
def _wait_for_earlier(t, nth, step, d, par, nl, rg, sw):
    """Wait until every range before ``t`` has finished its forces of ``step`` (their rows
    hold the other entries on range ``t``'s boundary disks), taking their blocks meanwhile.
    Returns the overlaps above the limit in the stolen blocks."""
    nbad = 0
    for q in range(t):
        while _atomic_load(sw.red, q * RED_STRIDE + R_FLAG) < step:
            taken = 0
            if sw.steal:
                taken, nb2 = _steal(q, nth, step, d, par, nl, rg, sw)
                nbad += nb2
            if taken == 0:
                _cpu_relax()
    return nbad


@jit
def _help_later(t, nth, step, d, par, nl, rg, sw):
    """Take the blocks left in the ranges after ``t`` (a thread done before the barrier)."""
    nbad = 0
    if not sw.steal:
        return nbad
    for q in range(t + 1, nth):
        _taken, nb2 = _steal(q, nth, step, d, par, nl, rg, sw)
        nbad += nb2
    return nbad
