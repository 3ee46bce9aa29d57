"""Planning throughput on the paper case beside the raw cost of one FCL collide.

Arm: the paper's Table 2 arm (TSL 2's joint values re-solved by IK, the paper's are
3 cm off), or the arm of a result.json given with --result.  Prints

* plans per second: RRTConnect queries between consecutive TSLs (each with OMPL's
  motion checks at 1 deg, simplification and the dense 1-deg re-check);
* state checks per second: inside those plans, and for the validator alone (one state
  per call as OMPL calls it, and batched);
* the floor: one FCL broadphase collide of the same geometry (all link boxes against
  all obstacles, transforms fixed) in a tight loop, and one box-box fcl.collide;
* the ratio of a state check's time to the floor, timed in back-to-back rounds (the
  median of the per-round ratios, so a change of machine load cancels);
* the python-fcl reference validator's time beside the default (compiled) one, and
  their agreement on --states random states (default 10,000; a state judged differently
  is shown with its clearance's distance from the margin);
* the same for the as-built arm's full geometry, as the pipeline plans it (snapped DH,
  link boxes + joint-module cylinders against the obstacles, and the SRDF's enabled body
  pairs kept out of contact).

Run: python bench/planning.py [--rounds 10] [--states 10000] [--result result.json]
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import fcl  # noqa: E402

from modsynth.engine.spec import TaskSpec  # noqa: E402
from modsynth.engine.composition import compose_modules, disabled_pairs  # noqa: E402
from modsynth.engine.synthesis.kinematics import dh_from_rows, dh_to_rows  # noqa: E402
from modsynth.engine.motion.task_motion import (joint_limits_of, make_validator, module_attachments, module_self_pairs,  # noqa: E402
                           resolve_joint_values)
from modsynth.engine.synthesis.collision import build_scene  # noqa: E402
from modsynth.engine.motion.planning import plan  # noqa: E402
from modsynth.engine.task import base_matrix  # noqa: E402
from modsynth.engine.motion.validity import StateValidator  # noqa: E402
from modsynth.engine.task import prepare_task

TABLE2_DH = np.array([[0.0, 1.0367, 0.25], [0.3, 1.0624, 0.0], [0.3, 0.0, 0.0]])
TABLE2_Q = np.array([[2.6063, 2.1362, 1.7242], [2.336, 2.8469, 2.0784], [1.4483, 0.2030, 0.6573]])


def _rate(fn, min_seconds: float = 1.0) -> float:
    """Calls of fn per second, timed over at least min_seconds."""
    n, t0 = 0, time.perf_counter()
    while True:
        fn()
        n += 1
        dt = time.perf_counter() - t0
        if dt >= min_seconds:
            return n / dt


def bench_plans(spec, dh, Q, rounds: int) -> None:
    v = make_validator(prepare_task(spec), dh)
    lim = joint_limits_of(prepare_task(spec), len(dh))
    ok = checks = 0
    t0 = time.perf_counter()
    worst = 0.0
    lengths: dict[int, list[float]] = {}
    for r in range(rounds):
        for k in range(len(Q) - 1):
            res = plan(v, Q[k], Q[k + 1], lim, time_budget_s=5.0, seed=r * 100 + k)
            ok += res.ok
            checks += res.states_checked
            worst = max(worst, res.planning_seconds)
            lengths.setdefault(k, []).append(res.length_rad)
    dt = time.perf_counter() - t0
    total = rounds * (len(Q) - 1)
    print(f"plans: {ok}/{total} succeeded in {dt:.2f} s -> {total / dt:.2f} plans/s "
          f"(slowest {worst:.2f} s, budget 5 s)")
    for k, ls in lengths.items():
        print(f"  segment {k}->{k + 1}: path length median {np.median(ls):.3f} rad "
              f"(straight line {np.linalg.norm(Q[k + 1] - Q[k]):.3f} rad)")
    print(f"state checks inside planning: {checks} -> {checks / dt:,.0f} checks/s "
          f"({1e6 * dt / checks:.1f} us per check incl. OMPL)")


def bench_checks(v, ref, n_states: int = 10000) -> None:
    """Validator alone (the default, compiled path ``v``, and the python-fcl reference
    ``ref``) on ``n_states`` random states, and their agreement on them (a state judged
    differently is shown with its exact clearance's distance from the margin)."""
    rng = np.random.default_rng(0)
    states = rng.uniform(-np.pi, np.pi, (n_states, len(v.dh)))
    for label, val in (("validator (compiled)", v), ("validator (python-fcl)", ref)):
        it = iter(range(10**9))
        one = _rate(lambda: val.is_valid(states[next(it) % len(states)]))
        t0 = time.perf_counter()
        valid = val.check_many(states)
        batch = len(states) / (time.perf_counter() - t0)
        print(f"{label}: {one:,.0f} checks/s one at a time ({1e6 / one:.1f} us), "
              f"{batch:,.0f} checks/s batched ({1e6 / batch:.1f} us); {100 * valid.mean():.0f}% of random states valid")
    differ = np.flatnonzero(v.check_many(states) != ref.check_many(states))
    print(f"agreement: {len(states) - len(differ)}/{len(states)} random states judged alike by both")
    for k in differ:
        c = ref.clearance(states[k])
        print(f"  state {k}: clearance {min(c.obstacle, c.self_) - ref.margin:+.3g} m from the margin ({c.describe(ref.margin)})")


def paired_ratio(v, floor, rounds: int = 40, chunk: int = 100) -> None:
    """Median over rounds of (time of ``chunk`` state checks) / (time of ``chunk`` raw
    collides), the two timed back to back in each round so load changes cancel."""
    rng = np.random.default_rng(1)
    states = rng.uniform(-np.pi, np.pi, (rounds * chunk, len(v.dh)))
    ratios, tc, tf = [], [], []
    for r in range(rounds):
        t0 = time.perf_counter()
        for q in states[r * chunk:(r + 1) * chunk]:
            v.is_valid(q)
        t1 = time.perf_counter()
        for _ in range(chunk):
            floor()
        t2 = time.perf_counter()
        ratios.append((t1 - t0) / (t2 - t1))
        tc.append((t1 - t0) / chunk)
        tf.append((t2 - t1) / chunk)
    print(f"ratio: one state check (one at a time, random states) costs {np.median(ratios):.2f}x one raw broadphase "
          f"collide (median of {rounds} paired rounds: {1e6 * np.median(tc):.1f} us vs {1e6 * np.median(tf):.1f} us)")


def bench_floor(v, q):
    """Raw FCL: the same boxes (and attachments) and obstacles, transforms fixed, collide
    in a tight loop.  Returns the collide as a callable."""
    rot, cen = v.pose_one(q)
    boxes = [fcl.CollisionObject(fcl.Box(v.width, v.width, float(v.length[s])), fcl.Transform(rot[s], cen[s]))
             for s in v.solid]
    boxes += [fcl.CollisionObject(a.geometry(), fcl.Transform(rot[k], cen[k]))
              for k, a in zip(v._att_ids, v.attachments)]
    links = fcl.DynamicAABBTreeCollisionManager()
    links.registerObjects(boxes)
    links.setup()
    obstacles = fcl.DynamicAABBTreeCollisionManager()
    obstacles.registerObjects(list(v.scene.fcl_objects))
    obstacles.setup()
    req = fcl.CollisionRequest()

    def manager_collide():
        links.collide(obstacles, fcl.CollisionData(request=req), fcl.defaultCollisionCallback)

    floor = _rate(manager_collide)
    pair = _rate(lambda: fcl.collide(boxes[-1], v.scene.fcl_objects[0], req))
    print(f"floor: one broadphase collide of {len(boxes)} boxes/cylinders vs {len(v.scene.fcl_objects)} obstacles: "
          f"{floor:,.0f}/s ({1e6 / floor:.1f} us); one box-box fcl.collide: {pair:,.0f}/s ({1e6 / pair:.1f} us)")
    return manager_collide


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--rounds", type=int, default=10)
    p.add_argument("--states", type=int, default=10000, help="random states for the agreement check")
    p.add_argument("--result", help="a result.json whose dh/joint_values to use instead of Table 2")
    args = p.parse_args()
    spec = TaskSpec.model_validate(json.loads((ROOT / "examples/paper_case.json").read_text()))
    if args.result:
        res = json.loads(Path(args.result).read_text())
        dh, Q0, label = dh_from_rows(res["dh"]), np.array(res["joint_values"]), args.result
    else:
        dh, Q0, label = TABLE2_DH, TABLE2_Q, "Table 2 arm"
    Q, notes = resolve_joint_values(prepare_task(spec), dh, Q0)
    print(f"paper case, {label} ({len(dh)} DoF), TSL joint values: {notes}")
    bench_plans(spec, dh, Q, args.rounds)
    v = make_validator(prepare_task(spec), dh)
    bench_checks(v, _reference(spec, dh), args.states)
    paired_ratio(v, bench_floor(v, Q[0]))
    if not args.result:
        bench_as_built(spec, args.states)


def bench_as_built(spec, n_states: int = 10000) -> None:
    """The Table 2 arm as the pipeline plans it: snapped, with its modules and SRDF pairs."""
    syn = {"status": "succeeded", "dh": dh_to_rows(TABLE2_DH), "joint_values": TABLE2_Q.tolist()}
    comp = compose_modules(prepare_task(spec), syn)
    m = comp.as_built.mapping
    atts = module_attachments(m, comp.exported, comp.catalog, spec.link_width)
    pairs = module_self_pairs(prepare_task(spec), m, comp.exported, comp.catalog, disabled_pairs(prepare_task(spec), comp))
    v = make_validator(prepare_task(spec), m.dh, atts, pairs)
    print(f"\nas-built {comp.exported} arm: link boxes + {len(atts)} module cylinders vs obstacles, "
          f"{len(pairs)} SRDF body pairs ({len(v.module_pairs)} part pairs) kept out of contact")
    bench_checks(v, _reference(spec, m.dh, atts, pairs), n_states)
    paired_ratio(v, bench_floor(v, comp.as_built.theta[0]))


def _reference(spec, dh, attachments=(), pairs=()) -> StateValidator:
    """The python-fcl validator (the reference) of the same arm and geometry."""
    scene = build_scene(spec)
    return StateValidator(dh, base_matrix(spec), spec.link_width, scene, spec.safety_margin, scene.names,
                          attachments, pairs, backend="fcl")


if __name__ == "__main__":
    main()
