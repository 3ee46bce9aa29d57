"""Shared helpers of the service/queue/e2e tests: databases, real processes, polling.

Each test gets its own database: a fresh SQLite file under ``tmp_path``, or a fresh
schema in the PostgreSQL at 127.0.0.1:5432 (db ``test``, user postgres), dropped after.
"""
from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import time
import uuid
from pathlib import Path
from typing import Callable, Iterator, Optional, TypeVar

import httpx
import pytest

ROOT = Path(__file__).resolve().parent.parent
PG_ADMIN_URL = "postgresql+psycopg://postgres@127.0.0.1:5432/test"
TINY_SPEC = {"name": "tiny", "task_locations": [{"position": [0.3, 0.0, 0.3]}],
             "dof_candidates": [2], "max_starts": 2}
#: succeeds at 2 DoF after ``max_starts`` failed 1-DoF starts (~30 ms each, progress after
#: each): a job of a few seconds that can be interrupted mid-run
MEDIUM_SPEC = {"name": "medium", "task_locations": [{"position": [0.3, 0.0, 0.3]}, {"position": [0.1, 0.3, 0.4]}],
               "dof_candidates": [1, 2], "max_starts": 300}
PAPER_SPEC = json.loads((ROOT / "examples" / "paper_case.json").read_text())
#: a design of a few seconds (2 DoF, three positions, one cube) for tests that need any
#: succeeded design to revise, not the paper case's search
SMALL_SPEC = {"name": "small", "task_locations": [{"position": [0.3, 0.0, 0.4]}, {"position": [0.2, 0.25, 0.35]},
                                                  {"position": [0.1, 0.3, 0.5]}],
              "obstacles": [{"type": "box", "size": [0.1, 0.1, 0.1], "position": [0.45, 0.3, 0.1]}],
              "dof_candidates": [2, 3, 4]}

#: queue timings for the process tests: short leases so a lost worker is noticed fast
FAST_QUEUE_ENV = {"MODSYNTH_LEASE_S": "3", "MODSYNTH_HEARTBEAT_S": "0.3", "MODSYNTH_POLL_S": "0.1",
                  "MODSYNTH_GRACE_S": "30"}

#: how long a test waits for a design job or a design run to end.  Only a hang reaches it:
#: the same job took 2.5x as long on this machine on a slow day, so it is generous
JOB_WAIT_S = 900
DESIGN_RUN_S = 900

T = TypeVar("T")


def pg_available() -> bool:
    try:
        with socket.create_connection(("127.0.0.1", 5432), timeout=1):
            return True
    except OSError:
        return False


def _pg_schema() -> Iterator[str]:
    from sqlalchemy import create_engine, text

    if not pg_available():
        pytest.fail("PostgreSQL is not reachable at 127.0.0.1:5432 (db test, user postgres): the "
                    "PostgreSQL tests need it; start it with `pg_ctlcluster --skip-systemctl-redirect "
                    "$(ls /etc/postgresql) main start`")
    schema = f"t_{uuid.uuid4().hex[:12]}"
    admin = create_engine(PG_ADMIN_URL)
    with admin.begin() as c:
        c.execute(text(f'CREATE SCHEMA "{schema}"'))
    try:
        yield f"{PG_ADMIN_URL}?options=-csearch_path%3D{schema}"
    finally:
        with admin.begin() as c:
            c.execute(text(f'DROP SCHEMA "{schema}" CASCADE'))
        admin.dispose()


@pytest.fixture(params=["sqlite", "postgresql"])
def db_url(request: pytest.FixtureRequest, tmp_path: Path) -> Iterator[str]:
    """A fresh database URL, once per backend."""
    if request.param == "sqlite":
        yield f"sqlite:///{tmp_path / 'modsynth.db'}"
    else:
        yield from _pg_schema()


@pytest.fixture
def pg_url() -> Iterator[str]:
    yield from _pg_schema()


def pid_alive(pid: int) -> bool:
    """True while ``pid`` runs (a zombie awaiting its reaper counts as gone)."""
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0] != "Z"
    except FileNotFoundError:
        return False


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def wait_for(pred: Callable[[], Optional[T]], timeout: float, what: str, every: float = 0.1) -> T:
    """Poll ``pred`` until it returns something truthy; fail naming ``what``."""
    end = time.monotonic() + timeout
    while True:
        value = pred()
        if value:
            return value
        if time.monotonic() > end:
            raise AssertionError(f"timed out after {timeout} s waiting for {what}")
        time.sleep(every)


class Cluster:
    """Real processes on one database: ``modsynth serve`` (API) and ``modsynth worker``s."""

    def __init__(self, url: str, tmp: Path, **env: str):
        self.env = {**os.environ, **FAST_QUEUE_ENV, **env, "MODSYNTH_DATABASE_URL": url,
                    "MODSYNTH_DATA_DIR": str(tmp), "PYTHONPATH": str(ROOT)}
        self.tmp = tmp
        self.port = free_port()
        self.base = f"http://127.0.0.1:{self.port}"
        self.api: Optional[subprocess.Popen] = None
        self.workers: list[subprocess.Popen] = []
        self.http = httpx.Client(base_url=self.base, timeout=10)

    def _spawn(self, args: list[str], log: str) -> subprocess.Popen:
        out = open(self.tmp / log, "ab")
        return subprocess.Popen([sys.executable, "-m", "modsynth.worker.cli", *args], cwd=ROOT,
                                env=self.env, stdout=out, stderr=subprocess.STDOUT)

    def start_api(self, workers: int = 0) -> None:
        self.api = self._spawn(["serve", "--host", "127.0.0.1", "--port", str(self.port),
                                "--workers", str(workers), "--log-level", "warning"], "api.log")
        wait_for(self._healthy, 30, "the API to answer /healthz")

    def _healthy(self) -> bool:
        try:
            return self.http.get("/healthz").status_code == 200
        except httpx.HTTPError:
            return False

    def stop_api(self) -> None:
        if self.api is not None and self.api.poll() is None:
            self.api.send_signal(signal.SIGTERM)
            self.api.wait(timeout=60)

    def start_worker(self) -> subprocess.Popen:
        p = self._spawn(["worker"], f"worker{len(self.workers)}.log")
        self.workers.append(p)
        return p

    def submit(self, spec: dict, key: Optional[str] = None) -> dict:
        headers = {"Idempotency-Key": key} if key else {}
        r = self.http.post("/designs", json=spec, headers=headers)
        assert r.status_code in (200, 202), r.text
        return r.json()

    def job(self, job_id: str) -> dict:
        r = self.http.get(f"/jobs/{job_id}")
        assert r.status_code == 200, r.text
        return r.json()

    def wait_status(self, job_id: str, statuses: set[str], timeout: float) -> dict:
        return wait_for(lambda: (j := self.job(job_id))["status"] in statuses and j, timeout,
                        f"job {job_id} to reach {statuses}")

    def design_outputs(self, design_id: str) -> tuple[dict, dict, dict[str, str]]:
        """(the stored spec, result.json, {robot.urdf, robot.srdf, paths.json: text}) of a design, over HTTP."""
        get = lambda p: self.http.get(f"/designs/{design_id}/{p}")  # noqa: E731
        files = {n: get(p).text for n, p in (("robot.urdf", "urdf"), ("robot.srdf", "srdf"), ("paths.json", "paths"))}
        return get("spec").json(), get("result").json(), files

    @staticmethod
    def job_offline(url: str, job_id: str):
        """The job read from the database directly (while the API is down)."""
        from modsynth.service.store import Store

        store = Store.open(url)
        try:
            return store.get_job(job_id)
        finally:
            store.close()

    def logs(self) -> str:
        return "\n".join(f"--- {p.name}\n{p.read_text(errors='replace')[-3000:]}"
                         for p in sorted(self.tmp.glob("*.log")))

    def close(self) -> None:
        try:
            self.stop_api()  # serve stops its own workers
        except subprocess.TimeoutExpired:
            pass
        for p in [*self.workers, self.api]:
            if p is not None and p.poll() is None:
                p.kill()
                p.wait()
        self.http.close()


@pytest.fixture
def cluster_factory(tmp_path: Path) -> Iterator[Callable[..., Cluster]]:
    made: list[Cluster] = []

    def make(url: str, **env: str) -> Cluster:
        c = Cluster(url, tmp_path, **env)
        made.append(c)
        return c

    yield make
    for c in made:
        c.close()
