"""Atomics, a spin barrier and reductions for numba kernels whose threads cooperate inside one
region, and the cycle counter of the step profile.

Contract: :func:`_barrier` and :func:`_check_in` are called by exactly ``nth`` threads that run
concurrently (the ``nth`` iterations of one ``prange(nth)``, one per thread) on a shared int64
array ``sync`` of :data:`SYNC_SIZE` zeros (fresh for every region). All the plain loads and
stores a thread makes before a barrier are visible to every thread after it: the arrival is a
sequentially consistent read-modify-write and the wait a sequentially consistent load, so they
order the surrounding memory operations (C++11 release/acquire) for the compiler and the CPU.

numba has no barrier inside ``prange``; one parallel region per phase costs 5-8 us of launch and
join with numba's ``omp`` layer, against about 0.35 us for one :func:`_barrier` between two
spinning threads (measured on the 2-core benchmark machine).

:func:`_check_in` guards against a threading layer that runs the iterations one after another
on one thread (then a barrier would wait forever): it waits a bounded number of spins and all
threads agree, through one compare-and-swap, on either "go" or "abort"; on abort no thread has
touched the shared state and the caller runs the steps on one thread instead (the serial
driver, :meth:`granflow.dem.system.System.advance`).

:func:`_publish` / :func:`_wait_for` are a one-way signal (a thread waits for a step counter of
another), for phases where only some threads depend on others. :func:`_sum_over_threads` sums
a few counts over the threads at a barrier.
"""

import platform

from llvmlite import ir
from numba import types
from numba.core import cgutils
from numba.extending import intrinsic

from granflow._numba import jit

#: int64 words of a sync array; counters on separate cache lines (64 bytes)
SYNC_SIZE = 32
S_COUNT = 0  # arrivals at the current barrier
S_GEN = 8  # barrier generation (bumped by the last arrival)
S_GO = 16  # check-in decision: 0 pending, 1 go, 2 abort
S_STATUS = 24  # a status word the caller may use (written before a barrier, read after)
#: spins of :func:`_check_in` before it gives up (about 0.1-1 s with ``pause``)
CHECKIN_SPINS = 1 << 22

_X86 = platform.machine().lower() in ("x86_64", "amd64", "i386", "i686")


def _item_pointer(context, builder, aty, arr, idx):
    ary = context.make_array(aty)(context, builder, arr)
    return cgutils.get_item_pointer(context, builder, aty, ary, [idx], wraparound=False)


@intrinsic
def _atomic_add(typingctx, arr, idx, val):
    """``old = arr[idx]; arr[idx] += val`` atomically (seq_cst); returns ``old``."""

    def codegen(context, builder, sig, args):
        ptr = _item_pointer(context, builder, sig.args[0], args[0], args[1])
        v = context.cast(builder, args[2], sig.args[2], sig.args[0].dtype)
        return builder.atomic_rmw("add", ptr, v, "seq_cst")

    return arr.dtype(arr, idx, val), codegen


@intrinsic
def _atomic_load(typingctx, arr, idx):
    """``arr[idx]`` read atomically (seq_cst)."""

    def codegen(context, builder, sig, args):
        ptr = _item_pointer(context, builder, sig.args[0], args[0], args[1])
        return builder.load_atomic(ptr, "seq_cst", 8)

    return arr.dtype(arr, idx), codegen


@intrinsic
def _atomic_store(typingctx, arr, idx, val):
    """``arr[idx] = val`` atomically (seq_cst)."""

    def codegen(context, builder, sig, args):
        ptr = _item_pointer(context, builder, sig.args[0], args[0], args[1])
        v = context.cast(builder, args[2], sig.args[2], sig.args[0].dtype)
        builder.store_atomic(v, ptr, "seq_cst", 8)
        return context.get_dummy_value()

    return types.void(arr, idx, val), codegen


@intrinsic
def _compare_and_swap(typingctx, arr, idx, expected, val):
    """If ``arr[idx] == expected`` set it to ``val`` (atomically, seq_cst); True if it did."""

    def codegen(context, builder, sig, args):
        ptr = _item_pointer(context, builder, sig.args[0], args[0], args[1])
        dt = sig.args[0].dtype
        e = context.cast(builder, args[2], sig.args[2], dt)
        v = context.cast(builder, args[3], sig.args[3], dt)
        res = builder.cmpxchg(ptr, e, v, "seq_cst", "seq_cst")
        return builder.extract_value(res, 1)

    return types.boolean(arr, idx, expected, val), codegen


@intrinsic
def _cpu_relax(typingctx):
    """The x86 ``pause`` hint in a spin loop (nothing on other CPUs)."""

    def codegen(context, builder, sig, args):
        if _X86:
            fnty = ir.FunctionType(ir.VoidType(), [])
            fn = cgutils.get_or_insert_function(builder.module, fnty, "llvm.x86.sse2.pause")
            builder.call(fn, [])
        return context.get_dummy_value()

    return types.void(), codegen


@jit
def _barrier(sync, nth):
    """Wait until all ``nth`` threads have arrived (sense-reversing central barrier)."""
    g = _atomic_load(sync, S_GEN)
    if _atomic_add(sync, S_COUNT, 1) == nth - 1:
        _atomic_store(sync, S_COUNT, 0)
        _atomic_add(sync, S_GEN, 1)
        return
    while _atomic_load(sync, S_GEN) == g:
        _cpu_relax()


@jit
def _check_in(sync, nth, spins):
    """First meeting of the ``nth`` threads of a region; True ("go") when all of them run at
    once, False ("abort", for every thread) when one waited more than ``spins`` spins."""
    if _atomic_add(sync, S_COUNT, 1) == nth - 1:
        _atomic_store(sync, S_COUNT, 0)
        _compare_and_swap(sync, S_GO, 0, 1)
    else:
        waited = 0
        while _atomic_load(sync, S_GO) == 0:
            _cpu_relax()
            waited += 1
            if waited > spins:
                _compare_and_swap(sync, S_GO, 0, 2)
    return _atomic_load(sync, S_GO) == 1


@jit
def _publish(flags, idx, value):
    """Make ``flags[idx] = value`` and everything this thread wrote before visible to threads
    that :func:`_wait_for` it."""
    _atomic_store(flags, idx, value)


@jit
def _wait_for(flags, idx, value):
    """Spin until ``flags[idx] >= value`` (set by :func:`_publish` in another thread)."""
    while _atomic_load(flags, idx) < value:
        _cpu_relax()


@intrinsic
def _cycles(typingctx):
    """The CPU's cycle counter (``llvm.readcyclecounter``; rdtsc on x86), for the profile."""

    def codegen(context, builder, sig, args):
        fnty = ir.FunctionType(ir.IntType(64), [])
        fn = cgutils.get_or_insert_function(builder.module, fnty, "llvm.readcyclecounter")
        return builder.call(fn, [])

    return types.int64(), codegen


#: int64 words per thread in the reduction buffer ``red`` (own cache lines: two sets of
#: reduction slots, used alternately, and the force-done flag)
RED_STRIDE = 16
R_FLAG = 8  # word of a thread's slots holding the last step whose forces it has finished


@jit
def _sum_over_threads(sync, red, t, nth, phase, a, b, c):
    """Sums over the ``nth`` threads of ``a``, ``b``, ``c`` (thread ``t``'s values), read after
    a barrier on ``sync``; ``red`` holds the slots (``nth * RED_STRIDE``), ``phase`` (the count
    of reductions so far) picks the slot set, so that a thread that runs ahead never overwrites
    sums another is still reading. One thread: (a, b, c)."""
    if nth == 1:
        return a, b, c
    q0 = 4 * (phase & 1)
    rb = t * RED_STRIDE + q0
    red[rb] = a
    red[rb + 1] = b
    red[rb + 2] = c
    _barrier(sync, nth)
    sa = 0
    sb = 0
    sc = 0
    for q in range(nth):
        sa += red[q * RED_STRIDE + q0]
        sb += red[q * RED_STRIDE + q0 + 1]
        sc += red[q * RED_STRIDE + q0 + 2]
    return sa, sb, sc
