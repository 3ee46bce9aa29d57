"""The queue worker: claim a job with a lease, run the pipeline, store the outcome.

One worker runs one job at a time in its main thread; a heartbeat thread renews the
lease every ``heartbeat_s`` and carries the latest stage/progress to the store.  The
pipeline's ``should_cancel`` callback (checked at every progress report) stops the job
when

- the user cancelled it (the heartbeat saw ``cancel_requested``) -> ``cancelled``;
- the lease was lost (this worker was frozen past its lease and the job re-queued) ->
  the attempt is abandoned; any write it tried would be rejected by the lease token;
- SIGTERM arrived and the grace period ran out -> the job is handed back (re-queued).

A stage may go seconds between progress reports (one multi-start of a large arm), so
the heartbeat thread does not wait for the next report: once the job must stop, it
interrupts the pipeline with SIGUSR1, whose handler raises :class:`Interrupted` (a
``BaseException``, so a stage's ``except Exception`` cannot swallow it) in the main
thread at its next bytecode, i.e. as soon as the current C call returns.

On SIGTERM the worker claims nothing more; a job that finishes within ``grace_s`` is
stored normally.  The worker lowers its own CPU priority (``os.nice``) so the API keeps
answering while designs compute.
"""
from __future__ import annotations

import logging
import os
import signal
import socket
import threading
import time
from typing import Callable, Optional

from service.jobs import Job
from service.retry import Action, HandedBack
from service.settings import Settings
from service.store import Store
from worker.kinds import STAGES, run_kind
from worker.outcome import summary
from worker.pipeline import Cancelled, DesignOutput

log = logging.getLogger("modsynth.worker")

INTERRUPT_SIGNAL = signal.SIGUSR1


class Interrupted(BaseException):
    """Raised in the pipeline by the interrupt signal when its job must stop."""


class Lease(threading.Thread):
    """Renews one job's lease and reports its progress until :meth:`release`."""

    def __init__(self, store: Store, job: Job, settings: Settings,
                 must_stop: Callable[[], bool], interrupt: Callable[[], None]):
        super().__init__(name=f"lease-{job.id[:8]}", daemon=True)
        self.store, self.job, self.settings = store, job, settings
        self.must_stop, self.interrupt = must_stop, interrupt
        self.stage: Optional[str] = None
        self.stages = STAGES[job.kind]  # the job kind's stages, in order
        self.progress = 0.0
        self.message: Optional[str] = None
        self.eta_s: Optional[float] = None
        self.started = time.monotonic()
        self.lost = False
        self.cancel_requested = False
        self._done = threading.Event()

    def report(self, stage: str, frac: float, msg: str) -> None:
        """The pipeline's progress callback: overall progress in [0, 1] over the stages,
        monotone (a stage never goes back to an earlier one, nor the fraction), the
        message as the CLI prints it, and the ETA [s] from the mean rate of progress."""
        i = self.stages.index(stage) if stage in self.stages else 0
        if self.stage in self.stages and i < self.stages.index(self.stage):
            stage = self.stage
        self.stage, self.message = stage, msg
        self.progress = max(self.progress, min(max((i + frac) / len(self.stages), 0.0), 1.0))
        self.eta_s = eta(time.monotonic() - self.started, self.progress)

    def run(self) -> None:
        last_ok = time.monotonic()
        while not self._done.wait(self.settings.heartbeat_s):
            if self._beat():
                last_ok = time.monotonic()
            elif time.monotonic() - last_ok > self.settings.lease_s:
                self.lost = True  # the database was out of reach for a whole lease
            if self.must_stop():
                self.interrupt()
            if self.lost:
                return

    def _beat(self) -> bool:
        """One heartbeat; False if the database could not be reached."""
        try:
            beat = self.store.heartbeat(self.job, self.stage, self.progress, self.settings.lease_s,
                                        self.message, self.eta_s)
        except Exception as e:  # the database is briefly unreachable: keep trying
            log.warning("heartbeat of job %s failed: %s", self.job.id, e)
            return False
        self.cancel_requested, self.lost = beat.cancel_requested, not beat.held
        return True

    def release(self) -> None:
        self._done.set()
        self.join()


def eta(elapsed_s: float, progress: float) -> Optional[float]:
    """Seconds left at the mean rate so far (None before 1 % of the work is done)."""
    if progress < 0.01:
        return None
    return round(elapsed_s * (1.0 - progress) / progress, 1)


class Worker:
    """The claim/run loop of one worker process."""

    def __init__(self, store: Store, settings: Settings, worker_id: Optional[str] = None):
        self.store, self.settings = store, settings
        self.id = worker_id or f"{socket.gethostname()}:{os.getpid()}"
        self.stop_deadline: Optional[float] = None  # monotonic time; set by SIGTERM
        self._wake = threading.Event()
        self._interruptible = False  # True only while the main thread runs the pipeline

    def install_signals(self) -> None:
        """SIGTERM/SIGINT stop the worker; the interrupt signal stops the running pipeline."""
        signal.signal(signal.SIGTERM, self.request_stop)
        signal.signal(signal.SIGINT, self.request_stop)
        signal.signal(INTERRUPT_SIGNAL, self._on_interrupt)

    def _on_interrupt(self, *_args: object) -> None:
        if self._interruptible:
            raise Interrupted("interrupted mid-stage")

    def _interrupt(self) -> None:
        if self._interruptible and threading.current_thread() is not threading.main_thread():
            signal.pthread_kill(threading.main_thread().ident, INTERRUPT_SIGNAL)

    def request_stop(self, *_args: object) -> None:
        """SIGTERM/SIGINT: claim nothing more; a running job has ``grace_s`` to finish."""
        if self.stop_deadline is None:
            self.stop_deadline = time.monotonic() + self.settings.grace_s
            log.info("worker %s stopping (grace %.1f s)", self.id, self.settings.grace_s)
        self._wake.set()

    def run(self) -> None:
        while self.stop_deadline is None:
            try:
                job = self.store.claim(self.id, self.settings.lease_s)
            except Exception as e:  # database down: wait and retry
                log.warning("claim failed: %s", e)
                job = None
            if job is None:
                self._wake.wait(self.settings.poll_s)
                continue
            try:
                self.run_job(job)
            except Exception:  # e.g. the database went away mid-write: the lease will expire
                log.exception("job %s: outcome not recorded; it is re-queued when its lease expires", job.id)

    def run_job(self, job: Job) -> None:
        log.info("job %s started: design %s, attempt %d, worker %s, kind %s", job.id, job.design_id,
                 job.attempts, self.id, job.kind)
        lease = Lease(self.store, job, self.settings, lambda: self._must_stop(lease), self._interrupt)
        lease.start()
        status = "not recorded (error)"
        try:
            status = self._run(job, lease)
        finally:
            lease.release()
            log.info("job %s ended: %s after %.1f s", job.id, status, time.monotonic() - lease.started)

    def _grace_over(self) -> bool:
        return self.stop_deadline is not None and time.monotonic() > self.stop_deadline

    def _must_stop(self, lease: Lease) -> bool:
        return lease.lost or lease.cancel_requested or self._grace_over()

    def _pipeline(self, job: Job, lease: Lease) -> DesignOutput:
        self._interruptible = True
        try:
            return run_kind(self.store, job, progress=lease.report, should_cancel=lambda: self._must_stop(lease))
        finally:
            self._interruptible = False

    def _run(self, job: Job, lease: Lease) -> str:
        """Run the job and record its outcome; returns the outcome for the log line."""
        try:
            out = self._pipeline(job, lease)
            if out.result.get("status") not in ("succeeded", "infeasible"):
                raise RuntimeError(f"the pipeline returned status {out.result.get('status')!r}")
        except (Cancelled, Interrupted) as e:
            return self._stopped(job, lease, str(e))
        except Exception as e:
            log.exception("job %s raised", job.id)
            decision = self.store.end_attempt(job, e)
            log.info("job %s: %s", job.id, decision.reason if decision else "stale attempt, not recorded")
            return ("not recorded (stale attempt)" if decision is None else
                    "failed" if decision.action is Action.fail else "re-queued after an error")
        lease.release()  # no heartbeat may race the final write
        status = out.result["status"]
        stage = lease.stages[-1] if status == "succeeded" else lease.stage  # the last stage that ran
        if not self.store.finish(job, out.result, out.artifacts, stage=stage,
                                 message=summary(out.result)):
            log.warning("job %s: lease lost before the result was stored; result discarded", job.id)
            return "not recorded (lease lost)"
        return status

    def _stopped(self, job: Job, lease: Lease, why: str) -> str:
        if lease.lost:
            log.warning("job %s: lease lost (%s); abandoning this attempt", job.id, why)
            return "abandoned (lease lost)"
        if lease.cancel_requested:
            self.store.cancelled(job, f"cancelled by request ({why})")
            return "cancelled"
        self.store.end_attempt(job, HandedBack(f"worker {self.id} shut down ({why})"))
        return "handed back (shutdown)"


def run_worker(settings: Settings) -> int:
    """Entry point of ``modsynth worker``: nice, install signal handlers, loop."""
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(name)s %(message)s")
    if settings.worker_nice:
        os.nice(settings.worker_nice)
    store = Store.open(settings.url())
    worker = Worker(store, settings)
    worker.install_signals()
    try:
        worker.run()
    finally:
        store.close()
    return 0
