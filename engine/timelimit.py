"""The time limit, enforced inside the process that runs the design.

The stages keep ``time_limit_s`` by themselves: each checks the deadline between (and,
in the solvers, inside) its steps, and stops with what it has.  A stage that is slow
between two checks (one long SLSQP iteration over many obstacles, an exact clearance of
a large scene) can still run past it, so :func:`hard_deadline` arms a wall-clock timer
(``SIGALRM``) in the process itself: at the hard deadline it raises
:class:`TimeLimitExceeded` in the main thread, wherever the run is (between two Python
bytecodes: a native call finishes first), and the pipeline ends the job as infeasible,
saying what was not tried.  Off the main thread (no signals there) it arms nothing.

Native code that calls back into Python (OMPL's planners call the state validity
checker) must not be unwound by an exception from a callback: such calls run
:func:`shielded`, and a deadline that falls inside is raised when the shield is left (the
planner's own work budget and wall backstop bound how long that is).
"""
from __future__ import annotations

import signal
import threading
import time
from contextlib import contextmanager
from typing import Iterator

#: the hard deadline past the soft one: the job ends within 10 % + 1 s of its time limit
HARD_FRACTION = 0.02
HARD_SLACK_S = 0.3


class TimeLimitExceeded(Exception):
    """Raised at the hard deadline of the run (module doc)."""


_shield = {"depth": 0, "pending": False}


@contextmanager
def shielded() -> Iterator[None]:
    """No :class:`TimeLimitExceeded` inside the block; one that fell due is raised at its end."""
    _shield["depth"] += 1
    try:
        yield
    finally:
        _shield["depth"] -= 1
    if _shield["depth"] == 0 and _shield["pending"]:
        _shield["pending"] = False
        raise TimeLimitExceeded("hard deadline reached inside a native call")


def hard_deadline_of(started: float, time_limit_s: float) -> float:
    """The hard deadline (time.monotonic()) of a run that started at ``started``."""
    return started + time_limit_s * (1.0 + HARD_FRACTION) + HARD_SLACK_S


@contextmanager
def hard_deadline(at: float) -> Iterator[None]:
    """Raise :class:`TimeLimitExceeded` in the block at ``at`` (time.monotonic())."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def fire(signum, frame):
        if _shield["depth"]:
            _shield["pending"] = True
            return
        raise TimeLimitExceeded(f"hard deadline reached ({at - time.monotonic():+.2f} s)")

    old = signal.signal(signal.SIGALRM, fire)
    signal.setitimer(signal.ITIMER_REAL, max(1e-3, at - time.monotonic()))
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0.0)
        signal.signal(signal.SIGALRM, old)
        _shield["pending"] = False
