"""Issue 24 items 5 and 6: running out of memory is told apart from a crash by the child's own
report and fails at once; no helper process outlives ``modsynth serve``.

Real forks under a real address-space limit (libstdc++'s own ``operator new``), a real
worker and store running the engine, a real ``modsynth serve`` killed with SIGKILL."""
from __future__ import annotations

import ctypes
import os
import signal
import time
from pathlib import Path

import numpy as np
import pytest

from modsynth.service.retry import AttemptCrashed, AttemptOutOfMemory
from tests.service_harness import SMALL_SPEC, cluster_factory, pid_alive, wait_for  # noqa: F401
from modsynth.worker.attempt import run_attempt

#: an unreachable first TSL: many fast failing starts, so the job runs for a while
# (1.40 m: within the reach bound of 2 joints, 1.41 m, so no precheck refuses it)
LONG_SPEC = {"name": "long", "task_locations": [{"position": [1.4, 0.0, 0.1]}, {"position": [0.3, 0.0, 0.3]}],
             "dof_candidates": [2], "max_starts": 400}


def _native_new(_progress) -> None:
    """C++'s operator new of 2 GiB, called as native code calls it: under the limit it throws
    std::bad_alloc, which nothing catches (std::terminate, SIGABRT)."""
    new = ctypes.CDLL("libstdc++.so.6")._Znwm
    new.restype, new.argtypes = ctypes.c_void_p, [ctypes.c_size_t]
    new(2 * 2**30)


def test_native_bad_alloc_is_out_of_memory_and_a_plain_abort_is_a_crash() -> None:
    with pytest.raises(AttemptOutOfMemory, match=r"memory limit of 300 MiB .*'std::bad_alloc'.*\(SIGABRT\)"):
        run_attempt(_native_new, lambda *a: None, lambda: False, memory_mb=300)
    with pytest.raises(AttemptCrashed, match=r"the engine crashed \(SIGABRT\)"):  # same signal, no memory report
        run_attempt(lambda _p: os.abort(), lambda *a: None, lambda: False, memory_mb=300)


@pytest.mark.timeout(120)
def test_a_design_out_of_memory_fails_at_once_naming_the_limit(cluster_factory, tmp_path: Path) -> None:  # noqa: F811
    """The real engine on a real design in a real ``modsynth worker`` whose attempts may map no
    more than 100 MiB (less than the worker maps already: the attempt cannot grow): the job
    fails on its first attempt (of 3) and says so with the limit, not as a crash."""
    c = cluster_factory(f"sqlite:///{tmp_path / 'oom.db'}", MODSYNTH_ATTEMPT_MEMORY_MB="100")
    c.start_api(workers=0)
    c.start_worker()
    job = c.wait_status(c.submit(SMALL_SPEC)["job_id"], {"succeeded", "infeasible", "failed"}, 90)
    assert job["status"] == "failed" and job["attempts"] == 1, (job, c.logs())
    assert "memory limit of 100 MiB (MODSYNTH_ATTEMPT_MEMORY_MB)" in job["error"], job["error"]
    assert "crashed" not in job["error"]


def _descendants(root: int) -> dict[int, str]:
    """Every process below ``root``: pid -> its command line."""
    children: dict[int, list[int]] = {}
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except (FileNotFoundError, ProcessLookupError):
            continue
        children.setdefault(int(fields[1]), []).append(int(stat.parent.name))
    out, todo = {}, [root]
    while todo:
        for pid in children.get(todo.pop(), []):
            try:
                out[pid] = (Path(f"/proc/{pid}/cmdline").read_bytes().replace(b"\0", b" ").decode()[:120])
            except FileNotFoundError:
                continue
            todo.append(pid)
    return out


@pytest.mark.timeout(120)
def test_kill_9_of_serve_leaves_no_process_behind(cluster_factory, tmp_path: Path) -> None:  # noqa: F811
    """serve with 2 workers, one computing (its attempt process too), after a body large enough
    for the validation process (and multiprocessing's resource tracker): after kill -9 of serve,
    every one of them is gone within 20 s (1.1-6.8 s measured: a busy worker hands its job back first)."""
    c = cluster_factory(f"sqlite:///{tmp_path / 'orphans.db'}")
    c.start_api(workers=2)
    rng = np.random.default_rng(0)
    cloud = {"type": "mesh", "vertices": (rng.uniform(-0.1, 0.1, (3000, 3)) + [3.0, 3.0, 0.0]).tolist(),
             "faces": rng.integers(0, 3000, (3000, 3)).tolist()}
    r = c.http.post("/designs", json={**LONG_SPEC, "obstacles": [cloud]})  # > 64 KiB: the validation process
    assert r.status_code == 202, r.text
    c.wait_status(r.json()["job_id"], {"running"}, 60)
    helpers = wait_for(lambda: (d := _descendants(c.api.pid)) and len(d) >= 5 and d, 30,
                       "2 workers, an attempt, the validation process and the resource tracker")
    kinds = " | ".join(helpers.values())
    assert "resource_tracker" in kinds and "multiprocessing" in kinds and "worker" in kinds, helpers
    os.kill(c.api.pid, signal.SIGKILL)
    c.api.wait()
    t0 = time.monotonic()
    left = wait_for(lambda: not any(pid_alive(p) for p in helpers) or None, 20, "no process left: " + str(
        {p: helpers[p] for p in helpers if pid_alive(p)})) and []
    print(f"{len(helpers)} processes below serve, all gone {time.monotonic() - t0:.1f} s after kill -9 of serve")
    assert left == []
