"""Helper processes end with their parent, however it ends (kill -9 included).

:func:`die_with_parent` is called in the child: on Linux ``PR_SET_PDEATHSIG`` (via ``prctl``)
when the child was forked by a thread that lives as long as its process, and in every case a
watchdog thread that ends the child once its parent is gone (``getppid()`` changes when the
parent dies: the child is re-parented).  The watchdog is what covers a child that a
short-lived thread started (``ProcessPoolExecutor`` starts its processes from the thread that
submits), where the death signal would come with that thread's end instead.
"""
from __future__ import annotations

import os
import signal
import sys
import threading
from typing import Optional

PR_SET_PDEATHSIG = 1
WATCH_S = 0.5


def die_with_parent(sig: Optional[int] = None, watch_s: Optional[float] = WATCH_S) -> None:
    """In the child: ``sig`` (e.g. SIGTERM, SIGKILL) when the parent's forking thread ends
    (Linux; None: no such signal), and SIGKILL within ``watch_s`` once the parent is gone
    (None: no watchdog, e.g. between fork and exec, where no thread may start)."""
    parent = os.getppid()
    if sig is not None and sys.platform.startswith("linux"):
        import ctypes

        ctypes.CDLL(None, use_errno=True).prctl(PR_SET_PDEATHSIG, int(sig))
    if os.getppid() != parent:  # the parent died before the signal was set up
        os.kill(os.getpid(), sig or signal.SIGKILL)
    if watch_s is not None:
        threading.Thread(target=_watch, args=(parent, watch_s), name="die-with-parent", daemon=True).start()


def _watch(parent: int, every_s: float) -> None:
    while os.getppid() == parent:
        threading.Event().wait(every_s)
    os.kill(os.getpid(), signal.SIGKILL)
