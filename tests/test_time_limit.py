"""time_limit_s holds whatever the scene (engine/timelimit.py): 200 spheres and 10 TSLs,
where one solver iteration is slow, end within the hard deadline, as infeasible, saying
what was not decided.  bench/time_limit.py measures the CLI from process start."""
from __future__ import annotations

import time

import numpy as np

from modsynth.engine.pipeline import run_design
from modsynth.engine.spec import TaskSpec
from modsynth.engine.timelimit import hard_deadline_of


def crowded_spec(time_limit_s: float, seed: int = 3) -> TaskSpec:
    """200 spheres of 3 cm around 10 position-only TSLs (none within 10 cm of a sphere)."""
    rng = np.random.default_rng(seed)
    obstacles: list[dict] = []
    while len(obstacles) < 200:
        p = rng.uniform([-0.8, -0.8, 0.0], [0.8, 0.8, 1.0])
        if np.linalg.norm(p[:2]) >= 0.15:
            obstacles.append({"type": "sphere", "radius": 0.03, "position": p.round(3).tolist()})
    tsls: list[dict] = []
    while len(tsls) < 10:
        p = rng.uniform([-0.5, -0.5, 0.2], [0.5, 0.5, 0.7])
        if all(np.linalg.norm(p - np.array(o["position"])) > 0.1 for o in obstacles):
            tsls.append({"position": p.round(3).tolist()})
    return TaskSpec.model_validate({"name": "spheres200", "task_locations": tsls, "obstacles": obstacles,
                                    "time_limit_s": time_limit_s, "seed": 0})


def test_200_spheres_and_10_tsls_end_within_the_time_limit():
    spec = crowded_spec(6.0)
    t0 = time.monotonic()
    r = run_design(spec, started=t0).result
    took = time.monotonic() - t0
    # the hard deadline is 2 % + 0.3 s past the limit; the result is assembled after it
    assert took <= hard_deadline_of(0.0, 6.0) + 0.5, took
    assert took <= 6.0 * 1.1 + 1.0
    assert r["status"] == "infeasible"
    assert "time limit of 6.0 s" in r["reason"] and ("not tried" in r["reason"] or "not decided" in r["reason"])
    assert r["stage_seconds"]["synthesis"] > 0
