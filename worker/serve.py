"""``modsynth worker``, ``modsynth serve`` and ``modsynth openapi``.

``serve`` is the embedded deployment: the API in this process and ``--workers N``
worker processes beside it (niced), all on one database (SQLite under
``MODSYNTH_DATA_DIR`` unless ``MODSYNTH_DATABASE_URL`` is set).  A supervisor thread
restarts a worker that died (with backoff, logged) and reaps expired leases itself, so a
job whose worker was lost is re-queued even while no worker is alive.
"""
from __future__ import annotations

import argparse
import json
import os
import signal
import logging
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Callable, Optional

from modsynth.service.lifetime import die_with_parent  # light: the settings are imported where used (not by `design`)

DEFAULT_OPENAPI = "openapi/openapi.json"


def cmd_worker(_args: argparse.Namespace) -> int:
    from modsynth.service.settings import Settings
    from modsynth.worker.runner import run_worker

    return run_worker(Settings())


def _die_with_parent() -> None:
    """In the child, between fork and exec (Linux): SIGTERM it when ``serve`` dies, even by
    SIGKILL (the threads that spawn workers, main and supervisor, live as long as ``serve``);
    the worker then hands its job back at once (:meth:`worker.runner.Worker.request_stop`)."""
    die_with_parent(signal.SIGTERM, watch_s=None)


def _spawn_worker() -> subprocess.Popen:
    root = str(Path(__file__).resolve().parent.parent)
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(p for p in (root, env.get("PYTHONPATH")) if p)
    preexec = _die_with_parent if sys.platform.startswith("linux") else None
    return subprocess.Popen([sys.executable, "-m", "modsynth.worker.cli", "worker"], env=env, preexec_fn=preexec)


#: restart backoff of a worker that keeps dying: 1, 2, 4 ... s, capped; reset once it has
#: lived ``RESTART_RESET_S``
RESTART_BASE_S, RESTART_CAP_S, RESTART_RESET_S = 1.0, 60.0, 60.0


class Supervisor(threading.Thread):
    """Keeps ``n`` workers alive and reaps expired leases every ``period_s``."""

    def __init__(self, n: int, reap: Callable[[], int], spawn: Callable[[], subprocess.Popen] = _spawn_worker,
                 period_s: float = 1.0, purge: Optional[Callable[[], int]] = None, purge_every_s: float = 60.0):
        super().__init__(name="supervisor", daemon=True)
        self.spawn, self.reap, self.period_s = spawn, reap, period_s
        self.purge, self.purge_every_s, self.purged_at = purge, purge_every_s, float("-inf")
        self.procs: list[subprocess.Popen] = [spawn() for _ in range(n)]
        self.born = [time.monotonic()] * n
        self.deaths = [0] * n  # deaths in a row of each slot
        self.due: list[Optional[float]] = [None] * n  # when a dead slot is restarted
        self.stopping = threading.Event()
        self.log = logging.getLogger("modsynth.serve")

    def run(self) -> None:
        while not self.stopping.wait(self.period_s):
            try:
                self.check()
            except Exception:  # noqa: BLE001 - e.g. a spawn that failed: next round again
                self.log.exception("supervisor round failed")

    def check(self) -> None:
        """One round: restart the workers that died (after their backoff), reap leases."""
        now = time.monotonic()
        for i, p in enumerate(self.procs):
            if p.poll() is None or self.stopping.is_set():  # poll() also reaps a dead child
                continue
            if self.due[i] is None:
                lived = now - self.born[i]
                self.deaths[i] = 1 if lived > RESTART_RESET_S else self.deaths[i] + 1
                delay = min(RESTART_BASE_S * 2 ** (self.deaths[i] - 1), RESTART_CAP_S)
                self.due[i] = now + delay
                self.log.warning("worker pid %d exited with %s after %.0f s; restarting it in %.0f s",
                                 p.pid, p.returncode, lived, delay)
            elif now >= self.due[i]:
                self.procs[i], self.born[i], self.due[i] = self.spawn(), now, None
                self.log.warning("worker restarted: pid %d (was pid %d)", self.procs[i].pid, p.pid)
        try:
            n = self.reap()
            if n:
                self.log.warning("re-queued or failed %d job(s) whose worker's lease expired", n)
        except Exception as e:  # the database is out of reach: the next round tries again
            self.log.warning("reaping expired leases failed: %s", e)
        if self.purge is not None and now - self.purged_at >= self.purge_every_s:
            self.purged_at = now
            try:
                n = self.purge()
                if n:
                    self.log.warning("retention: purged %d design(s)", n)
            except Exception as e:  # noqa: BLE001 - retried at the next period
                self.log.warning("retention purge failed: %s", e)

    def stop(self, grace_s: float) -> None:
        self.stopping.set()
        if self.is_alive():
            self.join()
        _stop_workers(self.procs, grace_s)


def _exit(_signum: int, _frame: object) -> None:
    raise SystemExit(0)


def _stop_workers(procs: list[subprocess.Popen], grace_s: float) -> None:
    for p in procs:
        if p.poll() is None:
            p.terminate()
    for p in procs:
        try:
            p.wait(timeout=grace_s + 5)
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait()


def cmd_serve(args: argparse.Namespace) -> int:
    import logging

    from modsynth.service.app import create_app
    from modsynth.service.settings import Settings
    from modsynth.service.store import Store
    from modsynth.worker.exports import DesignExports
    from modsynth.worker.task_imports import TaskImports
    from modsynth.worker.pages import DesignPages
    from modsynth.worker.server import run_server

    settings = Settings()
    logging.basicConfig(level=args.log_level.upper(), format="%(asctime)s %(name)s %(message)s")
    try:
        Store.open(settings.url()).close()  # the schema exists before any worker polls
    except Exception as e:  # noqa: BLE001 - said in one line, naming the setting
        where = "MODSYNTH_DATABASE_URL" if settings.database_url else f"MODSYNTH_DATA_DIR ({settings.data_dir.resolve()})"
        print(f"modsynth serve: cannot open the database at {where}: {type(e).__name__}: {e}", file=sys.stderr)
        return 2
    # uvicorn shuts down on SIGTERM/SIGINT, then re-raises the signal to the handler it
    # found: make that handler an exit, so the workers below are always stopped
    signal.signal(signal.SIGTERM, _exit)
    signal.signal(signal.SIGINT, _exit)
    reaper = Store.open(settings.url())
    days = settings.retention_days
    purge = (lambda: reaper.purge_before(time.time() - days * 86400)) if days else None
    supervisor = Supervisor(args.workers, reaper.reap_expired, purge=purge)
    supervisor.start()
    try:
        run_server(create_app(settings, pages=DesignPages(), exporter=DesignExports(), importer=TaskImports()),
                   args.host, args.port, args.log_level, settings.header_timeout_s, settings.max_connections)
    finally:
        supervisor.stop(settings.grace_s)
        reaper.close()
    return 0


def openapi_document() -> dict:
    from modsynth.service.app import create_app
    from modsynth.service.settings import Settings

    return create_app(Settings()).openapi()


def openapi_text() -> str:
    """The committed form of the OpenAPI document (sorted keys, 2-space indent)."""
    return json.dumps(openapi_document(), indent=2, sort_keys=True) + "\n"


def cmd_openapi(args: argparse.Namespace) -> int:
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(openapi_text())
    print(f"wrote {out}", file=sys.stderr)
    return 0


def add_service_commands(sub: argparse._SubParsersAction) -> None:
    """Register ``worker``, ``serve`` and ``openapi`` on the CLI's subparsers."""
    w = sub.add_parser("worker", help="run one queue worker (until SIGTERM)")
    w.set_defaults(func=cmd_worker)
    s = sub.add_parser("serve", help="run the HTTP API and N workers")
    s.add_argument("--host", default="127.0.0.1", help="address to bind (default 127.0.0.1; 0.0.0.0 for all)")
    s.add_argument("--port", type=int, default=8000, help="TCP port (default 8000)")
    s.add_argument("--workers", type=int, default=2, help="worker processes (default 2; 0: API only)")
    s.add_argument("--log-level", default="info", choices=["critical", "error", "warning", "info", "debug"],
                   help="uvicorn's and the workers' log level (default info)")
    s.set_defaults(func=cmd_serve)
    o = sub.add_parser("openapi", help="write the OpenAPI document")
    o.add_argument("--out", default=DEFAULT_OPENAPI, help=f"file to write (default {DEFAULT_OPENAPI})")
    o.set_defaults(func=cmd_openapi)
