"""The queue worker: claim a job with a lease, run the pipeline, store the outcome.

One worker runs one job at a time; a heartbeat thread renews the lease every
``heartbeat_s``, carries the latest stage/progress to the store and records that the
worker is alive (``GET /readyz`` looks for it).  The main thread watches the attempt and
stops the job when

- the user cancelled it (the heartbeat saw ``cancel_requested``) -> ``cancelled``;
- the lease was lost (this worker was frozen past its lease and the job re-queued) ->
  the attempt is abandoned; any write it tried would be rejected by the lease token;
- SIGTERM arrived and the grace period ran out -> the job is handed back (re-queued).

Each attempt's engine work runs in a child process under a memory limit
(:mod:`worker.attempt`): a segfault, a runaway footprint or any exception of the engine
ends that attempt, never the worker.  A stage may go seconds between progress reports
(one multi-start of a large arm), so the worker does not wait for the next report: once
the job must stop, it kills the child at once.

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

from modsynth.service.jobs import Job
from modsynth.service.retry import Action, HandedBack
from modsynth.service.tables import make_engine
from modsynth.service.settings import Settings
from modsynth.service.store import Store
from modsynth.worker.attempt import AttemptStopped, run_attempt
from modsynth.worker.kinds import STAGES, overall, run_kind
from modsynth.worker.outcome import summary
from modsynth.engine.pipeline import Cancelled, DesignOutput

log = logging.getLogger("modsynth.worker")

class Lease(threading.Thread):
    """Renews one job's lease and reports its progress until :meth:`release`."""

    def __init__(self, store: Store, job: Job, settings: Settings, *_unused: object):
        """The trailing arguments (once a stop test and an interrupt) are ignored: the
        worker now stops an attempt by killing its engine process."""
        super().__init__(name=f"lease-{job.id[:8]}", daemon=True)
        self.store, self.job, self.settings = store, job, settings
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
        done = overall(self.job.kind, stage, frac)
        i = self.stages.index(stage) if stage in self.stages else 0
        if self.stage in self.stages and i < self.stages.index(self.stage):
            stage = self.stage
        self.stage, self.message = stage, msg
        self.progress = max(self.progress, done)
        self.eta_s = eta(time.monotonic() - self.started, self.progress)

    def run(self) -> None:
        last_ok = time.monotonic()
        while not self._done.wait(self.settings.heartbeat_s):
            if self._beat() and self._present():
                last_ok = time.monotonic()
            elif time.monotonic() - last_ok > self.settings.lease_s:
                self.lost = True  # the database was out of reach for a whole lease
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

    def _present(self) -> bool:
        try:
            self.store.worker_beat(self.job.worker_id or "")
        except Exception as e:  # noqa: BLE001 - as a failed heartbeat
            log.warning("presence of worker %s not recorded: %s", self.job.worker_id, e)
            return False
        return True

    def release(self) -> None:
        self._done.set()
        if self.ident is not None:  # started
            self.join()


def eta(elapsed_s: float, progress: float) -> Optional[float]:
    """Seconds left at the mean rate so far (None before 1 % of the work is done)."""
    if progress < 0.01:
        return None
    return round(elapsed_s * (1.0 - progress) / progress, 1)


#: the longest wait between two failed claims [s]
CLAIM_BACKOFF_CAP_S = 30.0


def claim_backoff(failures: int, poll_s: float) -> float:
    """Seconds before the next claim after ``failures`` failed ones in a row (0: ``poll_s``)."""
    return min(poll_s * 2 ** failures, max(CLAIM_BACKOFF_CAP_S, poll_s))


class Worker:
    """The claim/run loop of one worker process."""

    def __init__(self, store: Store, settings: Settings, worker_id: Optional[str] = None):
        self.store, self.settings = store, settings
        self.id = worker_id or f"{socket.gethostname()}:{os.getpid()}"
        self.stop_deadline: Optional[float] = None  # monotonic time; set by SIGTERM
        self.parent = os.getppid()  # a SIGTERM once it is gone (serve died): no grace
        self._wake = threading.Event()

    def install_signals(self) -> None:
        """SIGTERM/SIGINT stop the worker (a running job has ``grace_s`` to finish)."""
        signal.signal(signal.SIGTERM, self.request_stop)
        signal.signal(signal.SIGINT, self.request_stop)

    def request_stop(self, *_args: object) -> None:
        """SIGTERM/SIGINT: claim nothing more; a running job has ``grace_s`` to finish."""
        if self.stop_deadline is None:
            self.stop_deadline = time.monotonic() + self.settings.grace_s
            log.info("worker %s stopping (grace %.1f s)", self.id, self.settings.grace_s)
        self._wake.set()

    def run(self) -> None:
        failures = 0  # claims failed in a row: the wait between them doubles, capped
        beat_at = 0.0
        while self.stop_deadline is None:
            try:
                if time.monotonic() - beat_at >= self.settings.heartbeat_s:  # /readyz sees this worker
                    self.store.worker_beat(self.id)
                    beat_at = time.monotonic()
                job = self.store.claim(self.id, self.settings.lease_s)
                failures = 0
            except Exception as e:  # database down: back off and retry
                failures += 1
                log.warning("claim failed (%d in a row; next try in %.1f s): %s", failures,
                            claim_backoff(failures, self.settings.poll_s), e)
                job = None
            if job is None:
                self._wake.wait(claim_backoff(failures, self.settings.poll_s))
                continue
            try:
                self.run_job(job)
            except Exception:  # e.g. the database went away mid-write: the lease will expire
                log.exception("job %s: outcome not recorded; it is re-queued when its lease expires", job.id)

    def run_job(self, job: Job) -> None:
        log.info("job %s started: design %s, attempt %d, worker %s, kind %s", job.id, job.design_id,
                 job.attempts, self.id, job.kind)
        lease = Lease(self.store, job, self.settings)
        status = "not recorded (error)"
        try:
            status = self._run(job, lease)
        finally:
            lease.release()
            log.info("job %s ended: %s after %.1f s", job.id, status, time.monotonic() - lease.started)

    def _grace_over(self) -> bool:
        """Stopping, and the grace period is over, or the parent is gone (serve died: its death
        signal came; checked here, not in the handler, because a multi-threaded parent's signal
        can come while its last threads still exit, before this process is re-parented)."""
        return self.stop_deadline is not None and (time.monotonic() > self.stop_deadline or
                                                   os.getppid() != self.parent)

    def _must_stop(self, lease: Lease) -> bool:
        return lease.lost or lease.cancel_requested or self._grace_over()

    def _pipeline(self, job: Job, lease: Lease) -> DesignOutput:
        """The job's engine work in a child process; the lease is renewed meanwhile."""
        url = self.settings.url()

        def engine(progress: Callable[[str, float, str], None]) -> DesignOutput:  # runs in the child
            self.store.engine.dispose(close=False)  # the parent's connections are not the child's
            store = Store(make_engine(url))
            return run_kind(store, job, progress=progress, should_cancel=lambda: False)

        memory = self.settings.attempt_memory_mb or None
        return run_attempt(engine, lease.report, lambda: self._must_stop(lease), memory,
                           on_start=lease.start, wall_s=self._wall_s(job))

    def _wall_s(self, job: Job) -> Optional[float]:
        """The attempt's hard wall-clock limit [s]: its design's ``time_limit_s`` plus the grace."""
        if not self.settings.attempt_grace_s:
            return None
        design = self.store.get_design(job.design_id)
        limit = (design.spec or {}).get("time_limit_s", 600.0) if design else 600.0
        return float(limit) + self.settings.attempt_grace_s

    def _run(self, job: Job, lease: Lease) -> str:
        """Run the job and record its outcome; returns the outcome for the log line."""
        try:
            out = self._pipeline(job, lease)
            if out.result.get("status") not in ("succeeded", "infeasible"):
                raise RuntimeError(f"the pipeline returned status {out.result.get('status')!r}")
        except (Cancelled, AttemptStopped) as e:
            return self._stopped(job, lease, str(e))
        except Exception as e:
            log.exception("job %s raised", job.id)
            decision = self.store.end_attempt(job, e)
            log.info("job %s: %s", job.id, decision.reason if decision else "stale attempt, not recorded")
            return ("not recorded (stale attempt)" if decision is None else
                    "failed" if decision.action is Action.fail else
                    "cancelled" if decision.action is Action.cancel else "re-queued after an error")
        lease.release()  # no heartbeat may race the final write
        status = out.result["status"]
        stage = lease.stages[-1] if status == "succeeded" else lease.stage  # the last stage that ran
        recorded = self.store.finish(job, out.result, out.artifacts, stage=stage, message=summary(out.result))
        if recorded is None:
            log.warning("job %s: lease lost before the result was stored; result discarded", job.id)
            return "not recorded (lease lost)"
        return recorded

    def _stopped(self, job: Job, lease: Lease, why: str) -> str:
        if lease.lost:
            log.warning("job %s: lease lost (%s); abandoning this attempt", job.id, why)
            return "abandoned (lease lost)"
        if lease.cancel_requested:
            self.store.cancelled(job, f"cancelled by request ({why})")
            return "cancelled"
        d = self.store.end_attempt(job, HandedBack(f"worker {self.id} stopped after its grace period"))
        return "cancelled" if d is not None and d.action is Action.cancel else "handed back (shutdown)"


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
        try:
            store.worker_gone(worker.id)
        except Exception as e:  # noqa: BLE001 - the row just goes stale
            log.warning("worker %s: presence not cleared: %s", worker.id, e)
        store.close()
    return 0
