"""The run loop's thread governor picks the faster of the configured count and 1 thread."""

import pytest

from granflow.dem.parallel import governor as G
from granflow.dem.parallel.governor import ThreadGovernor


def run(gov, speed, chunks, steps=2000):
    """Feed ``chunks`` chunks; ``speed(k, threads)`` is the per-step time of chunk k."""
    used = []
    for k in range(chunks):
        n = gov.next_threads()
        gov.record(n, steps, steps * speed(k, n))
        used.append(n)
    return used


def test_one_thread_configured_never_chooses():
    gov = ThreadGovernor(1)
    assert not gov.active
    assert run(gov, lambda k, n: 1e-4, 100) == [1] * 100
    assert gov.summary() == {"configured": 1, "steps": {"1": 200_000}, "checks": 0, "switches": 0}


def test_idle_machine_keeps_the_configured_count_and_checks_rarely():
    gov = ThreadGovernor(2)
    used = run(gov, lambda k, n: 1e-4 / n, 10_000)
    assert gov.current == 2 and gov.switches == 0
    # the first check after WINDOW + 1 chunks (one warm-up chunk at 1 thread, then the check),
    # then at doubling intervals capped at 400: about 30 checks in 10000 chunks
    first = G.WINDOW + 2
    assert used[:first] == [2] * first and used[first : first + 2] == [1, 1]
    assert used.count(1) == gov.checks + 1
    assert 20 <= gov.checks <= 40
    assert used.count(1) / len(used) < 0.005


def test_a_busy_core_switches_to_one_thread_at_once_and_back_when_it_is_free():
    gov = ThreadGovernor(2)

    def speed(k, n):
        busy = 100 <= k < 2000  # another program takes one core: 2 threads 2.5x slower than 1
        return (5.2e-4 if busy else 1.1e-4) if n == 2 else 2.1e-4

    used = run(gov, speed, 4000)
    # the slowdown at chunk 100 is seen after WINDOW chunks; the first 1-thread chunk is its
    # warm-up, the next one decides
    first_one = used.index(1, 95)
    assert first_one <= 100 + 2
    assert used[first_one + 2 : first_one + 2 + G.MIN_INTERVAL] == [1] * G.MIN_INTERVAL
    busy = used[first_one + 2 : 2000]
    assert busy.count(1) / len(busy) > 0.95  # checks of 2 threads while busy: rare
    # back to 2 threads within one check interval of the core becoming free
    back = next(k for k in range(2000, 4000) if used[k] == 2 and used[k + 1] == 2)
    assert back - 2000 <= G.MAX_INTERVAL + 2
    assert used[-100:] == [2] * 100
    assert gov.switches == 2


def test_a_core_busy_from_the_start_is_found_within_a_few_chunks():
    gov = ThreadGovernor(2)
    used = run(gov, lambda k, n: 5.2e-4 if n == 2 else 2.1e-4, 200)
    assert used.index(1) == G.WINDOW + 2 and gov.current == 1
    assert used[G.WINDOW + 2 : G.WINDOW + 2 + G.MIN_INTERVAL] == [1] * G.MIN_INTERVAL


def test_a_check_needs_a_clear_margin():
    gov = ThreadGovernor(2)
    # 1 thread only 2 % faster than 2 threads: not worth a switch
    run(gov, lambda k, n: 1.0e-4 if n == 2 else 0.98e-4, 2000)
    assert gov.switches == 0 and gov.current == 2


def test_short_chunks_count_steps_but_decide_nothing():
    gov = ThreadGovernor(2)
    run(gov, lambda k, n: 1e-4 / n, 10)
    checks, since = gov.checks, gov.since_check
    # the few steps before a phase ends: the call's fixed cost makes them look 100x slower
    for _ in range(5):
        gov.record(2, 3, 3 * 1e-2)
    assert not gov.check_due and gov.since_check == since and gov.checks == checks
    # of the first 10 chunks, 8 ran on 2 threads (2 on 1: the warm-up and the first check)
    assert gov.summary()["steps"]["2"] == 8 * 2000 + 15


def test_bad_thread_count():
    with pytest.raises(ValueError, match="threads must be >= 1"):
        ThreadGovernor(0)
