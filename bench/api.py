"""Benchmark: GET /jobs/{id} while 2 workers are busy, against a bare endpoint.

Starts ``modsynth serve --workers 2`` (real uvicorn, real worker processes) on a temporary
SQLite file, keeps both workers busy with long designs, then drives closed-loop load
(``--clients`` keep-alive connections) at ``GET /healthz`` (a bare FastAPI endpoint that
touches no database: the baseline) and at ``GET /jobs/{id}`` on the same server, and prints
requests/s, p50 and p99 latency of each and the ratio.

    python bench/api.py [--seconds 8] [--clients 4] [--worker-nice 10] [--client auto|wrk|python]

The load comes from wrk (Debian package ``wrk``) when it is on PATH, else from Python
threads in this process (which then compete with the server for the 2 cores).
"""
from __future__ import annotations

import argparse
import os
import re
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import httpx
import numpy as np

ROOT = Path(__file__).resolve().parent.parent
#: unreachable first TSL: thousands of fast failing multi-starts, i.e. minutes of CPU
BUSY_SPEC = {"name": "busy", "task_locations": [{"position": [1.5, 0.0, 0.3]}, {"position": [0.3, 0.0, 0.3]}],
             "dof_candidates": [2], "max_starts": 1000}


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def load_python(base: str, path: str, seconds: float, clients: int) -> tuple[float, float, float]:
    """Closed-loop load from ``clients`` threads (keep-alive): (req/s, p50 [ms], p99 [ms])."""
    lat: list[list[float]] = [[] for _ in range(clients)]
    end = time.perf_counter() + seconds

    def client(out: list[float]) -> None:
        with httpx.Client(base_url=base, timeout=10) as c:
            while time.perf_counter() < end:
                t = time.perf_counter()
                r = c.get(path)
                out.append(time.perf_counter() - t)
                assert r.status_code == 200, r.text

    threads = [threading.Thread(target=client, args=(lat[i],)) for i in range(clients)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    x = np.array([v for vs in lat for v in vs])
    return len(x) / seconds, np.percentile(x, 50) * 1e3, np.percentile(x, 99) * 1e3


_UNIT_MS = {"us": 1e-3, "ms": 1.0, "s": 1e3}


def load_wrk(base: str, path: str, seconds: float, clients: int) -> tuple[float, float, float]:
    """The same load from wrk (a C load generator in its own process, one thread)."""
    out = subprocess.run(["wrk", "-t1", f"-c{clients}", f"-d{seconds:.0f}s", "--latency", base + path],
                         capture_output=True, text=True, check=True).stdout
    assert "Non-2xx" not in out, out
    rps = float(re.search(r"Requests/sec:\s+([\d.]+)", out).group(1))
    p = {q: float(v) * _UNIT_MS[u] for q, v, u in re.findall(r"^\s+(50|99)%\s+([\d.]+)(us|ms|s)\s*$", out, re.M)}
    return rps, p["50"], p["99"]


def report(name: str, m: tuple[float, float, float]) -> tuple[float, float, float]:
    print(f"{name:28s} {m[0]:8.0f} req/s   p50 {m[1]:6.2f} ms   p99 {m[2]:6.2f} ms")
    return m


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=8.0)
    ap.add_argument("--clients", type=int, default=4)
    ap.add_argument("--worker-nice", type=int, default=10)
    ap.add_argument("--client", choices=["auto", "wrk", "python"], default="auto",
                    help="load generator: wrk if on PATH (auto), else Python threads")
    args = ap.parse_args()
    tmp = Path(tempfile.mkdtemp(prefix="modsynth-bench-"))
    port = free_port()
    base = f"http://127.0.0.1:{port}"
    env = {**os.environ, "MODSYNTH_DATA_DIR": str(tmp), "MODSYNTH_WORKER_NICE": str(args.worker_nice),
           "PYTHONPATH": str(ROOT)}
    env.pop("MODSYNTH_DATABASE_URL", None)
    server = subprocess.Popen([sys.executable, "-m", "modsynth.worker.cli", "serve", "--port", str(port),
                               "--workers", "2", "--log-level", "warning"], cwd=ROOT, env=env)
    try:
        http = httpx.Client(base_url=base, timeout=10)
        for _ in range(300):
            try:
                if http.get("/healthz").status_code == 200:
                    break
            except httpx.HTTPError:
                time.sleep(0.1)
        jobs = [http.post("/designs", json={**BUSY_SPEC, "seed": i}).json()["job_id"] for i in range(2)]
        while [http.get(f"/jobs/{j}").json()["status"] for j in jobs] != ["running", "running"]:
            time.sleep(0.2)
        time.sleep(1.0)  # both workers past their imports, computing
        use_wrk = args.client == "wrk" or (args.client == "auto" and shutil.which("wrk"))
        load = load_wrk if use_wrk else load_python
        print(f"2 workers busy (nice +{args.worker_nice}); {args.clients} connections from "
              f"{'wrk' if use_wrk else 'Python threads'}, {args.seconds:.0f} s each")
        bare = report("GET /healthz (bare)", load(base, "/healthz", args.seconds, args.clients))
        job = report("GET /jobs/{id}", load(base, f"/jobs/{jobs[0]}", args.seconds, args.clients))
        states = [http.get(f"/jobs/{j}").json()["status"] for j in jobs]
        assert states == ["running", "running"], f"workers were not busy throughout: {states}"
        print(f"ratio GET /jobs/{{id}} / bare: throughput {job[0] / bare[0]:.2f}x, "
              f"p50 {job[1] / bare[1]:.2f}x, p99 {job[2] / bare[2]:.2f}x")
        for j in jobs:
            http.post(f"/jobs/{j}/cancel")
    finally:
        server.send_signal(signal.SIGTERM)
        server.wait(timeout=60)
    return 0


if __name__ == "__main__":
    sys.exit(main())
