"""Seconds per stage of one design run (``result.json``'s ``stage_seconds``).

A :class:`StageClock` keeps *exclusive* wall time per stage name: entering a stage pauses
the one it is nested in, so the stages add up to the run's time (a design checked from
inside the multi-start's callback counts as ``as_built``/``planning``/..., not as
``multi_start``).  :func:`stage` times a block against the clock of the current run (set
by :func:`clock`), and does nothing outside a run, so stage code can be called alone.
"""
from __future__ import annotations

import time
from contextlib import contextmanager
from contextvars import ContextVar
from typing import Iterable, Iterator, Optional, TypeVar

T = TypeVar("T")


class StageClock:
    """Exclusive seconds per stage name (``seconds``: name -> s)."""

    def __init__(self) -> None:
        self.seconds: dict[str, float] = {}
        self.workers: dict[str, float] = {}  # stage seconds of work items in worker processes
        self._stack: list[list] = []  # [name, start of its current exclusive interval]

    @contextmanager
    def stage(self, name: str) -> Iterator[None]:
        now = time.perf_counter()
        if self._stack:
            outer = self._stack[-1]
            self.seconds[outer[0]] = self.seconds.get(outer[0], 0.0) + now - outer[1]
        self._stack.append([name, now])
        try:
            yield
        finally:
            now = time.perf_counter()
            inner, start = self._stack.pop()
            self.seconds[inner] = self.seconds.get(inner, 0.0) + now - start
            if self._stack:
                self._stack[-1][1] = now

    def add_workers(self, seconds: dict[str, float]) -> None:
        """Add a worker process's stage seconds (a work item's own clock) to ``workers``."""
        for k, v in seconds.items():
            self.workers[k] = self.workers.get(k, 0.0) + v

    @staticmethod
    def rounded(seconds: dict[str, float]) -> dict[str, float]:
        return {k: round(v, 3) for k, v in sorted(seconds.items(), key=lambda kv: -kv[1])}


_CLOCK: ContextVar[Optional[StageClock]] = ContextVar("modsynth_stage_clock", default=None)


@contextmanager
def clock() -> Iterator[StageClock]:
    """A fresh clock for the run inside the block."""
    c = StageClock()
    token = _CLOCK.set(c)
    try:
        yield c
    finally:
        _CLOCK.reset(token)


def current() -> Optional[StageClock]:
    return _CLOCK.get()


@contextmanager
def stage(name: str) -> Iterator[None]:
    """Time the block as stage ``name`` of the current run (no-op outside one)."""
    c = _CLOCK.get()
    if c is None:
        yield
        return
    with c.stage(name):
        yield


def timed_iter(name: str, items: Iterable[T]) -> Iterator[T]:
    """``items`` with the time spent producing each item counted as stage ``name`` (a lazy
    generator's work happens in its ``next``)."""
    it = iter(items)
    while True:
        with stage(name):
            try:
                item = next(it)
            except StopIteration:
                return
        yield item
