"""Issue 11 item 10: big bodies do not block everyone.  A real ``modsynth serve``; six
7.6 MB specs upload at once while ``/healthz`` is polled: its p99 stays under 50 ms."""
from __future__ import annotations

import json
import subprocess
import sys
import threading
import time
from pathlib import Path

import httpx
import numpy as np

from tests.service_harness import cluster_factory  # noqa: F401


def _big_spec() -> bytes:
    """A valid spec of about 7.6 MB: two meshes of 50,000 + 30,000 vertices."""
    rng = np.random.default_rng(0)
    verts = (rng.uniform(-0.2, 0.2, (50_000, 3)) + [1.5, 1.5, 0.0]).tolist()
    faces = rng.integers(0, 50_000, (100_000, 3)).tolist()
    small = {"type": "mesh", "vertices": verts[:30_000], "faces": [f for f in faces if max(f) < 30_000][:25_000]}
    spec = {"name": "big", "task_locations": [{"position": [0.3, 0.0, 0.3]}], "dof_candidates": [2],
            "obstacles": [{"type": "mesh", "name": "big", "vertices": verts, "faces": faces}, small]}
    return json.dumps(spec).encode()


def test_healthz_p99_stays_under_50_ms_while_six_big_specs_upload(cluster_factory, tmp_path: Path) -> None:  # noqa: F811
    raw = _big_spec()
    assert 7.0e6 < len(raw) < 8 * 2**20
    c = cluster_factory(f"sqlite:///{tmp_path / 'load.db'}")
    c.start_api()
    latencies: list[float] = []
    done = threading.Event()

    (tmp_path / "big.json").write_bytes(raw)
    uploader = (  # in a process of its own: six 8 MB sends here would contend with the probe for the GIL
        "import httpx, sys, threading\n"
        "raw = open(sys.argv[2], 'rb').read(); codes = []\n"
        "def up():\n"
        "    with httpx.Client(base_url=sys.argv[1], timeout=120) as h:\n"
        "        codes.append(h.post('/designs', content=raw, headers={'content-type': 'application/json'}).status_code)\n"
        "ts = [threading.Thread(target=up) for _ in range(6)]\n"
        "[t.start() for t in ts]; [t.join() for t in ts]; print(codes)\n")

    def probe() -> None:
        with httpx.Client(base_url=c.base, timeout=10) as h:
            while not done.is_set():
                t = time.perf_counter()
                assert h.get("/healthz").status_code == 200
                latencies.append(time.perf_counter() - t)
                time.sleep(0.01)

    prober = threading.Thread(target=probe)
    prober.start()
    out = subprocess.run([sys.executable, "-c", uploader, c.base, str(tmp_path / "big.json")],
                         capture_output=True, text=True, timeout=300)
    done.set()
    prober.join()
    assert out.stdout.strip() == str([202] * 6), out.stderr
    latencies.sort()
    p99 = latencies[int(0.99 * (len(latencies) - 1))]
    assert len(latencies) > 50 and p99 < 0.050, f"/healthz p99 {p99 * 1e3:.0f} ms over {len(latencies)} probes"
    # a design read of such a design does not parse its 7.6 MB spec
    did = c.http.get("/designs?limit=1").json()["items"][0]["id"]
    assert c.http.get(f"/designs/{did}").json()["spec"]["n_obstacles"] == 2
