"""engine.parallel.ordered_map on a real pool of forked workers: results in order and the
same as inline; a slow head does not leave the other worker idle; an abandoned map's
running items end at their next check_abort, so the pool is free for the next work."""
from __future__ import annotations

import time

from modsynth.engine import parallel


def _sleepy(k: int, seconds: float) -> tuple[int, float, float]:
    """(k, start, end) [time.monotonic()] of an item that sleeps ``seconds``."""
    t0 = time.monotonic()
    time.sleep(seconds)
    return k, t0, time.monotonic()


def _long_loop(seconds: float) -> str:
    """Runs ``seconds`` unless abandoned: check_abort between short steps."""
    t0 = time.monotonic()
    while time.monotonic() - t0 < seconds:
        parallel.check_abort()
        time.sleep(0.01)
    return "ran to the end"


def _quick() -> float:
    return time.monotonic()


def test_results_in_order_and_as_inline() -> None:
    durations = [0.3, 0.01, 0.2, 0.0, 0.05, 0.15, 0.0, 0.01, 0.1, 0.02]
    args = [(k, d) for k, d in enumerate(durations)]
    with parallel.executor_for({}, 2) as pool:
        got = [r[0] for r in parallel.ordered_map(pool, _sleepy, iter(args))]
    inline = [r[0] for r in parallel.ordered_map(parallel.InlineExecutor(), _sleepy, iter(args))]
    assert got == inline == list(range(len(durations)))


def test_a_slow_head_does_not_leave_a_worker_idle() -> None:
    args = [(0, 1.5)] + [(k, 0.05) for k in range(1, 12)]
    with parallel.executor_for({}, 2) as pool:
        results = list(parallel.ordered_map(pool, _sleepy, iter(args)))
    head_end = results[0][2]
    started_meanwhile = [k for k, t0, _ in results[1:] if t0 < head_end]
    # the other worker took the next items while the head slept, up to the results held ahead
    assert len(started_meanwhile) >= parallel.AHEAD - 1, started_meanwhile


def test_an_abandoned_map_frees_the_pool() -> None:
    with parallel.executor_for({}, 2) as pool:
        it = parallel.ordered_map(pool, _long_loop, iter([(0.0,), (30.0,), (30.0,), (30.0,)]))
        assert next(it) == "ran to the end"
        t0 = time.monotonic()
        time.sleep(0.2)  # the 30 s items are running on both workers
        it.close()  # nobody takes them: they end at their next check_abort
        done = pool.submit(_quick).result(timeout=10)
        assert done - t0 < 3.0
