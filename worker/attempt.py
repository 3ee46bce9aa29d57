"""One attempt's engine work in a child process, so that no spec can kill its worker.

The worker forks a child per attempt; the child runs the engine under an address-space
limit (``RLIMIT_AS``) and sends its progress reports and its answer back through a pipe.
The worker (the parent) keeps the lease, watches the pipe and the child, and

- a segfault or any death by signal of the child -> :class:`AttemptCrashed`;
- the child out of its memory limit -> :class:`AttemptOutOfMemory`, told by the child's own
  report, never guessed from an exit code: a ``MemoryError`` it caught (sent through the
  pipe; also an ENOMEM OS error, a library the loader could not map), or, where native code died of it, its last words on stderr (which the parent reads
  through a pipe of its own and relays): libstdc++'s ``std::bad_alloc`` termination, OpenBLAS's
  failed allocation, glibc's ``Cannot allocate memory`` (:data:`OOM_REPORTS`);
- the child still running at its hard wall-clock limit -> it is killed,
  :class:`AttemptTimedOut` (a backstop: the engine keeps ``time_limit_s`` by its own
  deadlines and returns a result; this catches a stage that does not);
- any other exception -> :class:`AttemptRaised` (its class name; the text stays in the log);
- the job must stop (cancel, lost lease, shutdown) -> the child is killed at once and
  :class:`AttemptStopped` is raised.

Queue side: it knows the retry policy's exceptions, not the stages.
"""
from __future__ import annotations

import errno
import logging
import multiprocessing as mp
import os
import resource
import signal
import time
from multiprocessing.connection import wait
from typing import Any, Callable, Optional

from modsynth.service.lifetime import die_with_parent
from modsynth.service.retry import TRANSIENT, AttemptCrashed, AttemptOutOfMemory, AttemptRaised, AttemptTimedOut

log = logging.getLogger("modsynth.worker")

Progress = Callable[[str, float, str], None]


class AttemptStopped(BaseException):
    """The attempt was stopped from outside (its child process was killed)."""


#: what a child that ran out of memory in native code writes on stderr as it dies
OOM_REPORTS = ("std::bad_alloc", "memoryerror", "cannot allocate memory", "you tried to allocate too many memory",
               "memory allocation", "out of memory", "failed to map segment from shared object")
#: a child that reported running out of memory on stderr and then neither answers nor
#: reports progress for this long [s] is stopped as out of memory (OpenBLAS may hang in exit())
OOM_STALL_S = 5.0
#: the last bytes of the child's stderr the parent keeps (its last words)
LAST_WORDS = 4096


def _child(target: Callable[[Progress], Any], conn: Any, memory_mb: Optional[int], stderr_fd: int) -> None:
    """The child: the worker's signals are not its own; it reports and answers via ``conn``,
    and its stderr (fd 2: Python's and native code's) goes to the parent through ``stderr_fd``."""
    for sig in (signal.SIGTERM, signal.SIGINT):
        signal.signal(sig, signal.SIG_IGN)  # the worker decides; it kills this process if need be
    os.dup2(stderr_fd, 2)
    os.close(stderr_fd)
    die_with_parent(signal.SIGKILL)  # the worker's main thread forks: it lives as long as the worker
    if memory_mb:
        _soft, hard = resource.getrlimit(resource.RLIMIT_AS)
        limit = memory_mb * 2**20
        resource.setrlimit(resource.RLIMIT_AS, (limit if hard == resource.RLIM_INFINITY else min(limit, hard), hard))
    try:
        out = target(lambda stage, frac, msg: conn.send(("progress", stage, frac, msg)))
    except BaseException as e:  # noqa: BLE001 - every failure is reported, classified by the parent
        if memory_mb and _out_of_memory_error(e):
            conn.send(("oom", f"{type(e).__name__}: {str(e)[:300]}".rstrip(": ")))
        else:
            log.exception("the engine raised")
            conn.send(("error", type(e).__name__, str(e)[:2000], isinstance(e, TRANSIENT)))
    else:
        conn.send(("done", out))
    conn.close()


def _out_of_memory_error(e: BaseException) -> bool:
    """The exception is the child's report of its memory limit: a MemoryError, an OS error
    ENOMEM, or a shared library the loader could not map (``failed to map segment``)."""
    return isinstance(e, MemoryError) or getattr(e, "errno", None) == errno.ENOMEM or \
        _oom_report(str(e)) is not None


def _oom_report(text: str) -> Optional[str]:
    """The first of :data:`OOM_REPORTS` in ``text`` (any case), or None."""
    low = text.lower()
    return next((r for r in OOM_REPORTS if r.lower() in low), None)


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
    err_r, err_w = os.pipe()
    proc = ctx.Process(target=_child, args=(target, send, memory_mb, err_w), name="modsynth-attempt")
    proc.start()
    send.close()
    os.close(err_w)
    stderr = _Relay(err_r)
    t0 = answered = time.monotonic()
    try:
        on_start()
        while True:
            if must_stop():
                raise AttemptStopped("interrupted mid-stage")
            if wall_s is not None and time.monotonic() - t0 > wall_s:
                raise AttemptTimedOut(f"the attempt ran past its hard wall-clock limit of {wall_s:g} s "
                                      "(time_limit_s plus MODSYNTH_ATTEMPT_GRACE_S) and was stopped")
            ready = wait([recv, err_r] if stderr.open else [recv], poll_s)
            if err_r in ready:
                stderr.pump()
            report = _oom_report(stderr.last) if memory_mb else None
            if report and time.monotonic() - max(stderr.at, answered) > OOM_STALL_S:
                raise _out_of_memory(memory_mb, f"native code reported {report!r}, then the engine stopped "
                                                f"answering for {OOM_STALL_S:g} s and was stopped")
            if recv not in ready:
                continue
            try:
                msg = recv.recv()
            except (EOFError, OSError):  # the child died without an answer: its last words say why
                proc.join()
                stderr.drain()
                report = _oom_report(stderr.last) if memory_mb else None
                if report:
                    raise _out_of_memory(memory_mb, f"native code reported {report!r}, then the engine died "
                                                    f"({_how(proc.exitcode)})") from None
                raise AttemptCrashed(_how(proc.exitcode)) from None
            answered = time.monotonic()
            if msg[0] == "progress":
                progress(*msg[1:])
            elif msg[0] == "done":
                return msg[1]
            elif msg[0] == "oom":
                raise _out_of_memory(memory_mb, msg[1])
            else:
                raise AttemptRaised(msg[1], msg[2], msg[3])
    finally:
        if proc.is_alive():
            proc.kill()
        proc.join()
        recv.close()
        stderr.close()


def _out_of_memory(memory_mb: Optional[int], how: str) -> AttemptOutOfMemory:
    return AttemptOutOfMemory(f"the attempt needed more than its memory limit of {memory_mb} MiB "
                              f"(MODSYNTH_ATTEMPT_MEMORY_MB): {how}")


class _Relay:
    """The child's stderr: relayed to this process's stderr, its last bytes kept."""

    def __init__(self, fd: int):
        self.fd, self.open, self.last, self.at = fd, True, "", 0.0  # at: when the last bytes came

    def pump(self) -> None:
        data = os.read(self.fd, 65536)
        if not data:
            self.open = False
            return
        os.write(2, data)  # the worker's own stderr, where the child's went before
        self.last = (self.last + data.decode("utf-8", "replace"))[-LAST_WORDS:]
        self.at = time.monotonic()

    def drain(self) -> None:
        while self.open and wait([self.fd], 1.0):  # the dead child's last words, up to its end of file
            self.pump()

    def close(self) -> None:
        os.close(self.fd)
