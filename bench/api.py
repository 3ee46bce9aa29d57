"""Benchmark: GET /jobs/{id} while 2 workers are busy, against a bare endpoint.

Starts ``modsynth serve --workers 2`` (real uvicorn, real worker processes) on a temporary
SQLite file, keeps both workers busy with long designs, then drives closed-loop load
(``--clients`` keep-alive connections) at ``GET /healthz`` (a bare FastAPI endpoint that
touches no database: the baseline) and at ``GET /jobs/{id}`` on the same server, and prints
requests/s, p50 and p99 latency of each and the ratio.

    python bench/api.py [--seconds 8] [--clients 4] [--worker-nice 10] [--client auto|wrk|python]

The load comes from wrk (Debian package ``wrk``) when it is on PATH, else from Python
threads in this process (which then compete with the server for the 2 cores).

``--follow N`` measures what issue 24 asks of live progress instead: N clients follow the two
busy jobs, half by ``GET /jobs/{id}/events`` (Server-Sent Events), half by conditional polls
(``If-None-Match``) 1 s apart, while ``GET /healthz`` (the baseline) and ``GET /jobs/{id}``
are probed every 50 ms; it prints both p50/p99 idle and under the followers, side by side,
and their ratio.  ``--database-url`` runs it on PostgreSQL (a fresh schema) instead of SQLite.

    python bench/api.py --follow 200 [--seconds 8] [--database-url postgresql+psycopg://...]
"""
from __future__ import annotations

import argparse
import asyncio
import json
import os
import random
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
# the far TSL (1.40 m) is within 2 joints' reach bound (1.41 m), so no precheck refuses it before the search
BUSY_SPEC = {"name": "busy", "task_locations": [{"position": [1.4, 0.0, 0.1]}, {"position": [0.3, 0.0, 0.3]}],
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


async def _probe(http: httpx.AsyncClient, path: str, into: list[float], end: float) -> None:
    """GET ``path`` every 50 ms until ``end`` (one connection of its own), latency of each."""
    while time.perf_counter() < end:
        t = time.perf_counter()
        r = await http.get(path)
        into.append(time.perf_counter() - t)
        assert r.status_code == 200, r.text
        await asyncio.sleep(0.05)


async def _poller(http: httpx.AsyncClient, path: str, into: list[float], end: float, counts: dict) -> None:
    """A client polling ``path`` 1 s apart with ``If-None-Match`` (304 while unchanged)."""
    tag = None
    await asyncio.sleep(random.random())
    while time.perf_counter() < end:
        t = time.perf_counter()
        r = await http.get(path, headers={"If-None-Match": tag} if tag else {})
        into.append(time.perf_counter() - t)
        assert r.status_code in (200, 304), r.text
        counts[r.status_code] = counts.get(r.status_code, 0) + 1
        tag = r.headers.get("etag", tag)
        await asyncio.sleep(1.0)


async def _streamer(http: httpx.AsyncClient, path: str, end: float, counts: dict) -> None:
    """A client following ``path`` (an event stream) until ``end``; counts its events."""
    await asyncio.sleep(random.random())
    try:
        async with http.stream("GET", path) as r:
            assert r.status_code == 200 and r.headers["content-type"].startswith("text/event-stream")
            async for line in r.aiter_lines():
                counts["events"] = counts.get("events", 0) + line.startswith("event: job")
    except httpx.HTTPError as e:
        counts["stream errors"] = counts.get("stream errors", 0) + 1
        counts["last error"] = repr(e)


async def follow_load(base: str, job_ids: list[str], followers: int, seconds: float) -> dict:
    """``followers`` clients follow ``job_ids`` for ``seconds`` (half event streams, half
    conditional polls 1 s apart, each starting within the first second):
    {"polls": [s], "counts": {...}}."""
    end = time.perf_counter() + seconds
    out: dict = {"polls": [], "counts": {}}
    limits = httpx.Limits(max_connections=followers + 4, max_keepalive_connections=followers + 4)
    async with httpx.AsyncClient(base_url=base, timeout=30, limits=limits) as http:
        tasks = []
        for i in range(followers):
            job = job_ids[i % len(job_ids)]
            tasks.append(asyncio.create_task(_poller(http, f"/jobs/{job}", out["polls"], end, out["counts"]) if i % 2
                                             else _streamer(http, f"/jobs/{job}/events", end, out["counts"])))
        await asyncio.sleep(seconds)
        for t in tasks:
            t.cancel()
        await asyncio.gather(*tasks, return_exceptions=True)
    return out


async def probes(base: str, job_id: str, seconds: float) -> dict:
    """/healthz and GET /jobs/{id} every 50 ms for ``seconds``, each on a connection of its own."""
    end = time.perf_counter() + seconds
    out: dict = {"healthz": [], "job": []}
    async with httpx.AsyncClient(base_url=base, timeout=30) as h, httpx.AsyncClient(base_url=base, timeout=30) as j:
        await asyncio.gather(_probe(h, "/healthz", out["healthz"], end), _probe(j, f"/jobs/{job_id}", out["job"], end))
    return out


def _pcts(x: list[float]) -> tuple[float, float]:
    return float(np.percentile(x, 50) * 1e3), float(np.percentile(x, 99) * 1e3)


def follow_report(base: str, jobs: list[str], followers: int, seconds: float, db: str) -> None:
    """The probes idle, then while ``followers`` follow the jobs from another process (so that
    its load does not delay the probes' own event loop), side by side."""
    idle = asyncio.run(probes(base, jobs[0], min(seconds, 1.5)))
    crowd = subprocess.Popen([sys.executable, __file__, "--followers-of", base, ",".join(jobs), str(followers),
                              str(seconds + 3.0)], stdout=subprocess.PIPE, text=True)
    time.sleep(1.5)  # every follower connected (they start within the first second)
    busy = asyncio.run(probes(base, jobs[0], seconds))
    c = json.loads(crowd.communicate(timeout=120)[0])
    print(f"{followers} followers ({followers - followers // 2} event streams, {followers // 2} conditional polls "
          f"1 s apart, from another process), 2 workers busy, {seconds:.0f} s, {db}")
    print(f"{'':28s} {'idle p50':>9s} {'p99':>8s}   {'followed p50':>12s} {'p99':>8s}")
    for name, key in (("GET /healthz (baseline)", "healthz"), ("GET /jobs/{id}", "job")):
        (a, b), (d, e) = _pcts(idle[key]), _pcts(busy[key])
        print(f"{name:28s} {a:7.1f} ms {b:5.1f} ms   {d:10.1f} ms {e:5.1f} ms")
    (_, hb), (_, jb) = _pcts(busy["healthz"]), _pcts(busy["job"])
    (_, hi), (_, ji) = _pcts(idle["healthz"]), _pcts(idle["job"])
    print(f"ratio GET /jobs/{{id}} / baseline p99: idle {ji / hi:.2f}x, followed {jb / hb:.2f}x; "
          f"followed / idle p99: baseline {hb / hi:.2f}x, GET /jobs/{{id}} {jb / ji:.2f}x")
    print(f"followers: {c['events']} events streamed, {c['200']} polls answered 200, {c['304']} answered 304 "
          f"(their p99 {c['polls_p99_ms']:.1f} ms, measured in the crowd's own loop), {c['errors']} stream errors "
          f"{c['last_error']}")
    print(f"RESULT db={db} jobs_p99_ms={jb:.1f} healthz_p99_ms={hb:.1f} idle_healthz_p99_ms={hi:.1f} events={c['events']} "
          f"not_modified={c['304']} stream_errors={c['errors']}")


def _crowd(base: str, jobs: str, followers: int, seconds: float) -> int:
    """``--followers-of``: run the followers, print what they saw as JSON."""
    out = asyncio.run(follow_load(base, jobs.split(","), followers, seconds))
    c = out["counts"]
    print(json.dumps({"events": c.get("events", 0), "200": c.get(200, 0), "304": c.get(304, 0),
                      "errors": c.get("stream errors", 0), "last_error": c.get("last error", ""),
                      "polls_p99_ms": _pcts(out["polls"])[1] if out["polls"] else 0.0}))
    return 0


def report(name: str, m: tuple[float, float, float]) -> tuple[float, float, float]:
    print(f"{name:28s} {m[0]:8.0f} req/s   p50 {m[1]:6.2f} ms   p99 {m[2]:6.2f} ms")
    return m


def main() -> int:
    if sys.argv[1:2] == ["--followers-of"]:
        return _crowd(sys.argv[2], sys.argv[3], int(sys.argv[4]), float(sys.argv[5]))
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=8.0)
    ap.add_argument("--clients", type=int, default=4)
    ap.add_argument("--worker-nice", type=int, default=10)
    ap.add_argument("--client", choices=["auto", "wrk", "python"], default="auto",
                    help="load generator: wrk if on PATH (auto), else Python threads")
    ap.add_argument("--follow", type=int, default=0, help="N clients following the jobs instead (see above)")
    ap.add_argument("--database-url", default=None, help="PostgreSQL URL (default: a temporary SQLite file)")
    args = ap.parse_args()
    tmp = Path(tempfile.mkdtemp(prefix="modsynth-bench-"))
    port = free_port()
    base = f"http://127.0.0.1:{port}"
    env = {**os.environ, "MODSYNTH_DATA_DIR": str(tmp), "MODSYNTH_WORKER_NICE": str(args.worker_nice),
           "PYTHONPATH": str(ROOT)}
    env.pop("MODSYNTH_DATABASE_URL", None)
    if args.database_url:
        env["MODSYNTH_DATABASE_URL"] = args.database_url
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
        if args.follow:
            follow_report(base, jobs, args.follow, args.seconds, "postgresql" if args.database_url else "sqlite")
            states = [http.get(f"/jobs/{j}").json()["status"] for j in jobs]
            assert states == ["running", "running"], f"workers were not busy throughout: {states}"
            for j in jobs:
                http.post(f"/jobs/{j}/cancel")
            return 0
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
        try:
            server.wait(timeout=60)
        except subprocess.TimeoutExpired:  # never leave it behind
            server.kill()
            server.wait()
            raise
    return 0


if __name__ == "__main__":
    sys.exit(main())
