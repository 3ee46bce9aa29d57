"""``modsynth worker``, ``modsynth serve`` and ``modsynth openapi``.

``serve`` is the embedded deployment: the API in this process and ``--workers N``
worker processes beside it (niced), all on one database (SQLite under
``MODSYNTH_DATA_DIR`` unless ``MODSYNTH_DATABASE_URL`` is set).
"""
from __future__ import annotations

import argparse
import json
import os
import signal
import subprocess
import sys
from pathlib import Path

from service.settings import Settings

DEFAULT_OPENAPI = "openapi/openapi.json"


def cmd_worker(_args: argparse.Namespace) -> int:
    from worker.runner import run_worker

    return run_worker(Settings())


def _die_with_parent() -> None:
    """In the child (Linux): SIGTERM it when ``serve`` dies, even by SIGKILL."""
    import ctypes

    PR_SET_PDEATHSIG = 1
    ctypes.CDLL(None, use_errno=True).prctl(PR_SET_PDEATHSIG, signal.SIGTERM)


def _spawn_workers(n: int) -> list[subprocess.Popen]:
    root = str(Path(__file__).resolve().parent.parent)
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(p for p in (root, env.get("PYTHONPATH")) if p)
    preexec = _die_with_parent if sys.platform.startswith("linux") else None
    return [subprocess.Popen([sys.executable, "-m", "worker.cli", "worker"], env=env,
                             preexec_fn=preexec) for _ in range(n)]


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

    import uvicorn

    from service.app import create_app
    from service.store import Store
    from worker.exports import DesignExports
    from worker.pages import DesignPages

    settings = Settings()
    logging.basicConfig(level=args.log_level.upper(), format="%(asctime)s %(name)s %(message)s")
    Store.open(settings.url()).close()  # the schema exists before any worker polls
    # uvicorn shuts down on SIGTERM/SIGINT, then re-raises the signal to the handler it
    # found: make that handler an exit, so the workers below are always stopped
    signal.signal(signal.SIGTERM, _exit)
    signal.signal(signal.SIGINT, _exit)
    procs = _spawn_workers(args.workers)
    try:
        uvicorn.run(create_app(settings, pages=DesignPages(), exporter=DesignExports()), host=args.host, port=args.port, log_level=args.log_level)
    finally:
        _stop_workers(procs, settings.grace_s)
    return 0


def openapi_document() -> dict:
    from service.app import create_app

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
