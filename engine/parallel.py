"""One seam for parallel work: an executor with the ``concurrent.futures`` interface.

The design search hands its expensive, independent work items (a design's as-built
check and planning) to an :class:`concurrent.futures.Executor` and reduces the results in
the order of submission, never of completion, so a spec and seed give the same design
on 1 core or 16 (:mod:`engine.design_search`).  The default is a pool of forked
processes sized to the cores that are free (:func:`usable_cores`; ``MODSYNTH_PROCESSES``
overrides it; 1 runs every item inline, in this process).  Any other executor with ``submit`` (a Dask
``distributed.Client``, a Ray-backed one) can stand behind the same seam, given work
items that carry what they need.

:func:`ordered_map` keeps every worker busy while its consumer waits for a slow head
(results are held for it, up to :data:`AHEAD`); when its consumer stops, the items it
will never take end at their next evaluation (:func:`check_abort`), so the work that
comes next (a design's check) does not wait behind them.  Neither changes a result: the
items are drawn and taken in order, and an abandoned item's result is never read.

Work items are module-level functions of picklable arguments.  The prepared Task holds
FCL objects, which do not pickle: a forked worker inherits it instead, from the state
given to :func:`executor_for` (read with :func:`inherited`).
"""
from __future__ import annotations

import multiprocessing as mp
import os
import time
from concurrent.futures import FIRST_COMPLETED, Executor, Future, ProcessPoolExecutor, wait
from contextlib import contextmanager
from collections import deque
from typing import Any, Callable, Iterable, Iterator, Optional

_STATE: dict[str, Any] = {}  # what forked workers inherit (set before the pool forks)
AHEAD = 6  # results an ordered_map may hold ahead of its consumer, running ones included (module doc)
MAP_SLOTS = 256  # abandon flags: one per ordered_map, reused round the ring
_FLAGS: Any = None  # a shared byte array (multiprocessing.RawArray) the pool's workers inherit
_CURRENT = -1  # in a worker: the flag slot of the ordered_map whose item runs here
_NEXT_SLOT = [0]


class Aborted(BaseException):
    """Raised in a work item whose ordered_map's consumer has stopped (:func:`check_abort`).

    A BaseException, so that no ``except Exception`` on the way swallows it."""


def check_abort() -> None:
    """Raise :class:`Aborted` inside a work item that nobody will take any more (its
    ordered_map was closed).  Long computations call it between steps (the optimizer's
    every evaluation); outside a work item it does nothing."""
    if _CURRENT >= 0 and _FLAGS is not None and _FLAGS[_CURRENT]:
        raise Aborted


def _tagged(slot: int, fn: Callable, *args: Any) -> Any:
    """``fn(*args)`` as an item of the ordered_map of flag ``slot`` (None once abandoned)."""
    global _CURRENT
    _CURRENT = slot
    try:
        return fn(*args)
    except Aborted:
        return None
    finally:
        _CURRENT = -1


def usable_cores() -> int:
    """The processes a pool gets: ``MODSYNTH_PROCESSES`` when set, else the cores this
    process may run on less the other processes running right now (the least of
    :data:`SAMPLES` reads of ``/proc/loadavg``'s runnable count over 40 ms; at least 1):
    on a busy machine the items run inline, where work run ahead would only slow the
    others.  The designs do not depend on it."""
    env = os.environ.get("MODSYNTH_PROCESSES", "").strip()
    if env:
        return max(1, int(env))
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)
    try:
        running = _runnable()
        for _ in range(SAMPLES - 1):
            time.sleep(SAMPLE_GAP_S)
            running = min(running, _runnable())
    except (OSError, ValueError, IndexError):
        return cores
    return max(1, min(cores, cores - (running - 1)))


SAMPLES, SAMPLE_GAP_S = 5, 0.01  # reads of the runnable count: a passing process (a kernel thread) is no load


def _runnable() -> int:
    """``/proc/loadavg``'s count of runnable processes now, this one included."""
    with open("/proc/loadavg") as f:
        return int(f.read().split()[3].split("/")[0])


class InlineExecutor(Executor):
    """Runs each item when it is submitted, in this process (the 1-core executor)."""

    inline = True

    def submit(self, fn, /, *args, **kwargs) -> Future:
        f: Future = Future()
        try:
            f.set_result(fn(*args, **kwargs))
        except BaseException as e:  # the caller's result() raises it, as a pool's would
            f.set_exception(e)
        return f


def _end_half_read(results) -> None:
    """A worker terminated while it sent a result leaves part of it in the result pipe, and
    the pool's manager thread waits for the rest for ever: the CLI hung at exit, where
    Python joins that thread.  With the workers gone, closing this process's write end
    (``results``, the pool's result queue) ends that read in EOF, which the manager takes
    for a broken pool, and it ends."""
    writer = getattr(results, "_writer", None)
    if writer is not None:
        writer.close()


def _die_with_parent() -> None:
    """A pool worker's initializer: the default SIGTERM (the pool's shutdown terminates
    workers; a handler inherited from the parent, such as the CLI's, would print a
    traceback from each) and SIGINT ignored (Ctrl-C is the parent's to handle); and Linux's
    PR_SET_PDEATHSIG, so that a worker whose parent is killed (kill -9 of an attempt) does
    not live on as an orphan."""
    import signal
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        import ctypes
        ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, int(signal.SIGKILL))  # PR_SET_PDEATHSIG = 1
    except (OSError, AttributeError):  # not Linux: the pool's own pipes end the worker
        pass


def inherited(key: str) -> Any:
    """A value of the state the current pool's workers inherited (or, inline, were given)."""
    return _STATE[key]


def is_inline(executor: Executor) -> bool:
    return bool(getattr(executor, "inline", False))


def width(executor: Executor) -> int:
    """How many items ``executor`` runs at once (1 inline)."""
    return 1 if is_inline(executor) else max(1, int(getattr(executor, "_max_workers", 1)))


def ordered_map(executor: Executor, fn: Callable, args: Iterable[tuple]) -> Iterator[Any]:
    """``fn(*a)`` for each ``a`` of ``args``, yielded in the order of ``args``.

    On a pool, one item runs per worker while the consumer waits for the head: as any of
    them ends, the next is submitted (up to :data:`AHEAD` results kept ahead of the
    consumer), so a slow head does not leave the other workers idle, and an item someone
    else submits (a design's check) waits for one item at most.  Inline, each item runs
    when the consumer asks for it.  ``args`` is drawn lazily and in order, so a seeded
    generator of starts draws the same values on any width.  Closing the iterator
    cancels the items not yet started and abandons the running ones (:func:`check_abort`)."""
    if is_inline(executor):
        for a in args:
            yield executor.submit(fn, *a).result()
        return
    pending: deque = deque()
    w = width(executor)
    it = iter(args)
    slot = -1
    if _FLAGS is not None:
        slot = _NEXT_SLOT[0] % MAP_SLOTS
        _NEXT_SLOT[0] += 1
        _FLAGS[slot] = 0

    def fill() -> None:
        while len(pending) < w + AHEAD and sum(not f.done() for f in pending) < w:
            a = next(it, None)
            if a is None:
                return
            pending.append(executor.submit(_tagged, slot, fn, *a) if slot >= 0 else executor.submit(fn, *a))

    try:
        fill()
        while pending:
            head = pending[0]
            while not head.done():
                wait([f for f in pending if not f.done()], return_when=FIRST_COMPLETED)
                fill()
            pending.popleft()
            yield head.result()
            fill()
    finally:
        if pending and slot >= 0:
            _FLAGS[slot] = 1
        for f in pending:
            f.cancel()


@contextmanager
def executor_for(state: dict[str, Any], processes: Optional[int] = None) -> Iterator[Executor]:
    """An executor whose work items can read ``state`` via :func:`inherited`: a pool of
    ``processes`` forked workers (default :func:`usable_cores`), or the inline executor
    for 1 (or where fork is not available).  On exit the workers are terminated, so no
    speculative item outlives the search that no longer needs it."""
    global _FLAGS
    n = usable_cores() if processes is None else max(1, processes)
    saved, saved_flags = dict(_STATE), _FLAGS
    _STATE.clear()
    _STATE.update(state)
    try:
        if n <= 1 or "fork" not in mp.get_all_start_methods():
            yield InlineExecutor()
            return
        ctx = mp.get_context("fork")
        _FLAGS = ctx.RawArray("b", MAP_SLOTS)  # before the fork: the workers share it
        pool = ProcessPoolExecutor(n, mp_context=ctx, initializer=_die_with_parent)
        try:
            yield pool
        finally:
            procs = list(getattr(pool, "_processes", {}).values())
            results = getattr(pool, "_result_queue", None)  # shutdown forgets it
            pool.shutdown(wait=False, cancel_futures=True)
            for p in procs:
                if p.is_alive():
                    p.terminate()
            for p in procs:
                p.join(5)
            _end_half_read(results)
    finally:
        _STATE.clear()
        _STATE.update(saved)
        _FLAGS = saved_flags
