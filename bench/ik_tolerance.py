"""Free-roll IK (the own solvers on a tool-axis tolerance) beside TRAC-IK on full poses.

``pytracik.ik`` takes a full pose and one epsilon for every twist component, so a free
roll cannot be passed to TRAC-IK as a bound; the own solvers (engine/motion/ik.py, ``_TolProblem``)
serve it.  This measures what that costs and what it buys, in one run:

* 6-DoF design (bench/ik.py's): random reachable poses, each with an extra roll about
  the tool axis.  TRAC-IK solves the full pose (the roll as given: reachable, a 6-DoF
  arm has the wrist roll); the own solver solves the same target with the roll free
  (tool axis within 0.0175 rad, position within 0.01 m).  Solve rate and median time
  of each, and the time ratio own / TRAC-IK.
* 5-DoF design (the same without its last joint): the same kind of targets.  TRAC-IK on
  the full pose can only fail (five joints cannot set the roll too); the own solver with
  the roll free should solve them.  Solve rates of both.

Every answer is checked apart from the solvers: the chain's FK, the tilt of its z axis
and the distance computed here.

Run: python bench/ik_tolerance.py [--targets 200] [--budget 0.05]
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from modsynth.engine.spec import TaskSpec  # noqa: E402
from modsynth.engine.motion.chain import Chain  # noqa: E402
from modsynth.engine.motion.ik import solve_ik  # noqa: E402
from modsynth.engine.synthesis.kinematics import rpy_from_matrix  # noqa: E402
from modsynth.engine.tolerance import tolerances_of  # noqa: E402

DH6 = np.array([[0.0, np.pi / 2, 0.3], [0.35, 0.0, 0.0], [0.05, np.pi / 2, 0.0],
                [0.0, -np.pi / 2, 0.3], [0.0, np.pi / 2, 0.0], [0.0, 0.0, 0.1]])
POS_TOL, AXIS_TOL = 0.01, 0.0175


def _roll(r: float) -> np.ndarray:
    return np.array([[np.cos(r), -np.sin(r), 0.0], [np.sin(r), np.cos(r), 0.0], [0.0, 0.0, 1.0]])


def run(dh: np.ndarray, targets: int, budget: float, seed: int = 0) -> dict:
    chain = Chain.from_dh(dh, np.tile([-np.pi, np.pi], (len(dh), 1)))
    rng = np.random.default_rng(seed)
    stats = {"tracik": [], "own": []}
    for _ in range(targets):
        T = chain.fk(rng.uniform(-np.pi, np.pi, len(dh)))
        R = T[:3, :3] @ _roll(rng.uniform(-np.pi, np.pi))
        tsl = {"position": T[:3, 3].tolist(), "orientation_rpy": rpy_from_matrix(R).tolist(),
               "tool_axis": {"angle": AXIS_TOL}}
        tol = tolerances_of(TaskSpec.model_validate({"task_locations": [tsl]}))
        seed_q = np.zeros(len(dh))
        for name, kw in (("tracik", {"rotation": R, "position_tolerance": 1e-4, "orientation_tolerance": 1e-4}),
                         ("own", {"tolerance": tol})):
            t0 = time.perf_counter()
            res = solve_ik(chain, T[:3, 3], seed_q=seed_q, time_budget_s=budget, rng=rng, **kw)
            dt = time.perf_counter() - t0
            F = chain.fk(res.q)
            tilt = np.arccos(np.clip(F[:3, 2] @ R[:, 2], -1, 1))
            ok = res.success and np.linalg.norm(F[:3, 3] - T[:3, 3]) <= POS_TOL and tilt <= AXIS_TOL
            stats[name].append((ok, dt))
    return {k: (float(np.mean([o for o, _ in v])), float(np.median([t for _, t in v]))) for k, v in stats.items()}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--targets", type=int, default=200)
    ap.add_argument("--budget", type=float, default=0.05)
    a = ap.parse_args()
    print(f"{'design':8} {'solver':28} {'solved':>7} {'median ms':>10}")
    for label, dh in (("6-DoF", DH6), ("5-DoF", DH6[:5])):
        s = run(dh, a.targets, a.budget)
        for name, what in (("tracik", "TRAC-IK, full pose"), ("own", "own, roll free (tool_axis)")):
            print(f"{label:8} {what:28} {s[name][0]:7.1%} {s[name][1] * 1e3:10.2f}")
        print(f"{label:8} ratio own / TRAC-IK median time: {s['own'][1] / s['tracik'][1]:.2f}; "
              f"solve rate own - TRAC-IK: {s['own'][0] - s['tracik'][0]:+.1%}")


if __name__ == "__main__":
    main()
