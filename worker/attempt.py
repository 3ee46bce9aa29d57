"""One attempt's engine work in a child process, so that no spec can kill its worker.

The worker forks a child per attempt; the child runs the engine under an address-space
limit (``RLIMIT_AS``) and sends its progress reports and its answer back through a pipe.
The worker (the parent) keeps the lease, watches the pipe and the child, and

- a segfault or any death by signal of the child -> :class:`AttemptCrashed`;
- ``MemoryError`` in the child (its limit reached) -> :class:`AttemptOutOfMemory`;
- the child still running at its hard wall-clock limit -> it is killed,
  :class:`AttemptTimedOut` (a backstop: the engine keeps ``time_limit_s`` by its own
  deadlines and returns a result; this catches a stage that does not);
- any other exception -> :class:`AttemptRaised` (its class name; the text stays in the log);
- the job must stop (cancel, lost lease, shutdown) -> the child is killed at once and
  :class:`AttemptStopped` is raised.

Queue side: it knows the retry policy's exceptions, not the stages.
"""
from __future__ import annotations

import logging
import multiprocessing as mp
import resource
import signal
import sys
import time
from typing import Any, Callable, Optional

from service.retry import TRANSIENT, AttemptCrashed, AttemptOutOfMemory, AttemptRaised, AttemptTimedOut

log = logging.getLogger("modsynth.worker")

Progress = Callable[[str, float, str], None]


class AttemptStopped(BaseException):
    """The attempt was stopped from outside (its child process was killed)."""


def _die_with_parent() -> None:
    """Linux: SIGKILL this process when its parent (the worker) dies, even by SIGKILL."""
    if sys.platform.startswith("linux"):
        import ctypes

        ctypes.CDLL(None, use_errno=True).prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG


def _child(target: Callable[[Progress], Any], conn: Any, memory_mb: Optional[int]) -> None:
    """The child: the worker's signals are not its own; it reports and answers via ``conn``."""
    for sig in (signal.SIGTERM, signal.SIGINT):
        signal.signal(sig, signal.SIG_IGN)  # the worker decides; it kills this process if need be
    _die_with_parent()
    if memory_mb:
        _soft, hard = resource.getrlimit(resource.RLIMIT_AS)
        limit = memory_mb * 2**20
        resource.setrlimit(resource.RLIMIT_AS, (limit if hard == resource.RLIM_INFINITY else min(limit, hard), hard))
    try:
        out = target(lambda stage, frac, msg: conn.send(("progress", stage, frac, msg)))
    except MemoryError:
        conn.send(("oom",))
    except BaseException as e:  # noqa: BLE001 - every failure is reported, classified by the parent
        log.exception("the engine raised")
        conn.send(("error", type(e).__name__, str(e)[:2000], isinstance(e, TRANSIENT)))
    else:
        conn.send(("done", out))
    conn.close()


def _how(exitcode: Optional[int]) -> str:
    if exitcode is not None and exitcode < 0:
        try:
            return signal.Signals(-exitcode).name
        except ValueError:
            return f"signal {-exitcode}"
    return f"exit code {exitcode}"


def run_attempt(target: Callable[[Progress], Any], progress: Progress, must_stop: Callable[[], bool],
                memory_mb: Optional[int], poll_s: float = 0.1,
                on_start: Callable[[], None] = lambda: None, wall_s: Optional[float] = None) -> Any:
    """Run ``target(progress)`` in a forked child; return its answer or raise (see the module doc).

    memory_mb : the child's address-space limit [MiB] (None: no limit); poll_s : how often
    ``must_stop`` is checked while the child runs [s]; on_start : called once the child is
    forked (threads started before the fork would be copied into the child half-way);
    wall_s : the child's hard wall-clock limit [s] (None: none).
    """
    ctx = mp.get_context("fork")
    recv, send = ctx.Pipe(duplex=False)
    proc = ctx.Process(target=_child, args=(target, send, memory_mb), name="modsynth-attempt")
    proc.start()
    send.close()
    t0 = time.monotonic()
    try:
        on_start()
        while True:
            if must_stop():
                raise AttemptStopped("interrupted mid-stage")
            if wall_s is not None and time.monotonic() - t0 > wall_s:
                raise AttemptTimedOut(f"the attempt ran past its hard wall-clock limit of {wall_s:g} s "
                                      "(time_limit_s plus MODSYNTH_ATTEMPT_GRACE_S) and was stopped")
            if not recv.poll(poll_s):
                continue
            try:
                msg = recv.recv()
            except (EOFError, OSError):  # the child died without an answer
                proc.join()
                raise AttemptCrashed(_how(proc.exitcode)) from None
            if msg[0] == "progress":
                progress(*msg[1:])
            elif msg[0] == "done":
                return msg[1]
            elif msg[0] == "oom":
                raise AttemptOutOfMemory(f"the attempt needed more than its memory limit of {memory_mb} MiB "
                                         "(MODSYNTH_ATTEMPT_MEMORY_MB)")
            else:
                raise AttemptRaised(msg[1], msg[2], msg[3])
    finally:
        if proc.is_alive():
            proc.kill()
        proc.join()
        recv.close()
