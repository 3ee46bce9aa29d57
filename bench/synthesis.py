"""Benchmark: the engine against a naive transcription of the paper's method.

Naive baseline (what a direct port of the paper's MATLAB fmincon set-up does):
  * objective f = sqrt(P_err) + sqrt(O_err) (geodesic orientation error), SLSQP with
    finite-difference gradients (scipy's default '2-point');
  * constraints -D - delta <= 0 with one python-fcl distance call per link box and
    obstacle pair (and per self pair) at every TSL, also differentiated by finite
    differences;
  * random multi-start from the same seeded rng, up to the same number of starts,
    stopping at the first feasible design; the same binary search and the same exact
    feasibility check.

Both run in the same process, one after the other, on each task.  Prints the wall
time, the DoF found and the speed ratio.  ``--cap S`` bounds the baseline per task
(a capped baseline makes the printed ratio a lower bound, marked '>=').

Usage: python bench/synthesis.py [--cap 240] [--starts 8]
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import time

import fcl
import numpy as np
from scipy.optimize import minimize
from threadpoolctl import threadpool_limits

sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))

from modsynth.engine.spec import TaskSpec  # noqa: E402
from tests.known_arm import known_arm_task  # noqa: E402
from modsynth.engine.synthesis.collision import link_box  # noqa: E402
from modsynth.engine.synthesis.kinematics import forward_kinematics, rotation_geodesic  # noqa: E402
from modsynth.engine.synthesis.link_model import segments, self_pairs  # noqa: E402
from modsynth.engine.synthesis.objective import make_problem, unpack  # noqa: E402
from modsynth.engine.synthesis.search import binary_search_order, evaluate_design, synthesize  # noqa: E402
from modsynth.engine.task import prepare_task


def _fcl_dist(o1, o2) -> float:
    req = fcl.DistanceRequest(enable_signed_distance=True)
    res = fcl.DistanceResult()
    return fcl.distance(o1, o2, req, res)


def naive_inner(spec: TaskSpec, n: int, deadline: float) -> bool:
    task = prepare_task(spec)
    scene = task.scene
    prob = make_problem(task, n)
    N = prob.N

    def f(x):
        dh, th = unpack(x, n, N)
        T = forward_kinematics(dh, th, prob.base)[:, -1]
        P = np.sum((T[:, :3, 3] - prob.p_target) ** 2)
        O = np.sum(np.where(prob.has_ori, rotation_geodesic(prob.R_target, T[:, :3, :3]), 0.0) ** 2)
        return np.sqrt(P) + np.sqrt(O)

    def g(x):
        dh, th = unpack(x, n, N)
        seg = segments(dh, forward_kinematics(dh, th, prob.base))
        pairs = self_pairs(seg.length)
        out = []
        for j in range(N):
            boxes = {s: link_box(seg, j, s, spec.link_width) for s in np.flatnonzero(seg.solid)}
            for s in range(2 * n):
                for ob in scene.fcl_objects:
                    out.append(_fcl_dist(boxes[s], ob) - prob.delta if s in boxes else 1.0)
            for p in range(n * (2 * n - 1)):  # fixed count: the candidate pairs
                if p < len(pairs):
                    out.append(_fcl_dist(boxes[pairs[p][0]], boxes[pairs[p][1]]) - prob.delta)
                else:
                    out.append(1.0)
        return np.array(out)

    rng = np.random.default_rng([spec.seed, n])
    for _ in range(spec.max_starts):
        if time.monotonic() > deadline:
            return False
        x0 = rng.uniform(prob.lo, prob.hi)
        sol = minimize(f, x0, method="SLSQP", bounds=list(zip(prob.lo, prob.hi)),
                       constraints=[{"type": "ineq", "fun": g}], options={"maxiter": 100})
        dh, th = unpack(sol.x, n, N)
        if evaluate_design(task, dh, th)["feasible"]:
            return True
    return False


def naive_synthesize(spec: TaskSpec, cap: float) -> tuple[int | None, bool]:
    deadline = time.monotonic() + cap
    with threadpool_limits(limits=1):  # the same BLAS setting as the engine
        best = binary_search_order(spec.dof_candidates, lambda n: naive_inner(spec, n, deadline))
    return best, time.monotonic() > deadline


def tasks():
    yield "paper_case", TaskSpec.model_validate(json.load(open("examples/paper_case.json")))
    yield "known 3-DoF, 3 poses (seed 1)", known_arm_task(3, 3, 1)[0]
    yield "known 4-DoF, 5 poses (seed 0)", known_arm_task(4, 5, 0)[0]


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--cap", type=float, default=240.0, help="baseline time cap per task [s]")
    ap.add_argument("--starts", type=int, default=None, help="override max_starts for both")
    args = ap.parse_args()
    print(f"{'task':34s} {'naive s':>9s} {'dof':>4s} {'engine s':>9s} {'dof':>4s} {'ratio':>9s}")
    for name, spec in tasks():
        if args.starts:
            spec = spec.model_copy(update={"max_starts": args.starts})
        t0 = time.perf_counter()
        r = synthesize(prepare_task(spec))
        te = time.perf_counter() - t0
        t0 = time.perf_counter()
        nd, capped = naive_synthesize(spec, args.cap)
        tn = time.perf_counter() - t0
        ratio = f"{'>=' if capped else ''}{tn / te:.1f}x"
        print(f"{name:34s} {tn:9.2f} {str(nd) + ('*' if capped else ''):>4s} {te:9.2f} "
              f"{str(r.dof):>4s} {ratio:>9s}", flush=True)
    print("* baseline hit its time cap: its DoF is the best found by then, the ratio a lower bound")


if __name__ == "__main__":
    main()
