"""Re-plan a designed arm for new task locations (the ``planning`` job kind).

The arm is the stored design's as-built arm, unchanged: its DH table, its exported H/L
sequence (joint-module cylinders, tool flange, the SRDF's enabled self-collision pairs,
the actuators' speeds), rebuilt from ``result.json`` with the stage functions of
:mod:`engine.composition` and :mod:`engine.motion.task_motion`.  For the new TSLs of the spec
(:func:`service.job_requests.plan_spec`):

1. **IK branches** (stage ``ik``): per TSL, distinct collision-free IK solutions
   (:func:`engine.motion.ik.solve_ik`, seeded with the design's TSL joint values, then random
   restarts; at most ``MAX_BRANCHES``, within ``IK_BUDGET_S``).  A TSL with none is
   unreachable, with the reason: beyond the arm's reach, no IK solution within the
   tolerances, or every solution collides (naming the obstacle or the body pair).
2. **Branch choice**: the sequence of branches with the least total joint-space
   distance between consecutive TSLs (dynamic programming over the branches).
3. **Planning** (stage ``planning``): each segment k -> k + 1 is planned with OMPL
   (:func:`engine.motion.planning.plan`, dense motion checks) from the chosen branch at k; when
   it cannot be planned to the chosen branch at k + 1, the other branches of TSL k + 1
   are tried, nearest first, and the branch that connects is kept.  Every planned
   segment is timed (:mod:`engine.motion.timing`) and its timed points are re-checked densely
   (joint steps <= 1 deg) with the validator before it is accepted.

Failure is a result: ``status`` is "succeeded" only when every TSL is reached and every
segment planned; otherwise "infeasible", and ``targets[k]`` / ``segments`` say which,
by index, and why.
"""
from __future__ import annotations

import json
import math
import time
from typing import Callable, Optional

import numpy as np

from modsynth.engine.spec import TaskSpec
from modsynth.engine import composition
from modsynth.engine.motion import task_motion as motion
from modsynth.engine.modules.as_built import AsBuilt
from modsynth.engine.export.names import prefix_paths, resolve_prefix
from modsynth.engine.motion.chain import Chain
from modsynth.engine.motion.ik import solve_ik
from modsynth.engine.synthesis.kinematics import dh_from_rows, is_full_turn
from modsynth.engine.modules.mapping import map_dh
from modsynth.engine.motion.planning import MAX_STEP, densify, plan
from modsynth.engine.task import Task, placed, prepare_task
from modsynth.engine.tolerance import Tolerances
from modsynth.engine.motion.timing import velocity_limits
from modsynth.engine.motion.validity import StateValidator

Progress = Callable[[float, str], None]
STAGES = ("ik", "planning")
MAX_BRANCHES = 6  # distinct IK solutions kept per TSL
IK_BUDGET_S = 3.0  # [s] per TSL
IK_PATIENCE = 40  # IK runs in a row without a new branch before a TSL's search stops
DISTINCT_RAD = 0.1  # [rad] two solutions are distinct branches when a joint differs by more
MAX_BRANCH_TRIES = 3  # goal branches tried per segment


def _noop(frac: float, msg: str) -> None:
    return None


def stored_arm(task: Task, result: dict) -> composition.Composition:
    """The composition of a stored design's as-built arm (its exported sequence selected).

    result : the design's ``result.json`` (``as_built`` and ``modules`` present).  The
    as-built DH table is re-mapped to the spec's catalog, which reproduces its units; a
    table that is not on that catalog's grid raises ValueError.
    """
    spec = task.spec
    if not result.get("as_built") or not result.get("modules"):
        raise ValueError("result: the design has no as-built arm (its synthesis did not succeed)")
    cat = task.catalog
    built = result["as_built"]
    dh = dh_from_rows(built["dh"])
    mapping = map_dh(dh, cat, spec.bounds)
    if not np.allclose(mapping.dh, dh, atol=1e-9) or mapping.k != result["modules"]["unit_types"]:
        raise ValueError("result.as_built.dh: not on the catalog's grid; the stored arm cannot be rebuilt")
    ab = AsBuilt(mapping, np.asarray(built["joint_values"], dtype=float), {"feasible": built["feasible"]}, [])
    return composition.Composition(cat, ab, [], result["modules"]["exported"], result["modules"]["reason"])


def reach(dh: np.ndarray) -> float:
    """Upper bound [m] of the tool's distance from the base origin: sum of sqrt(a^2 + d^2)."""
    return float(np.hypot(dh[:, 0], dh[:, 2]).sum())


def ik_branches(chain: Chain, validator: StateValidator, tol: Tolerances, seeds: list[np.ndarray],
                rng: np.random.Generator, budget_s: float = IK_BUDGET_S) -> tuple[list[np.ndarray], dict]:
    """Distinct collision-free IK solutions (each (n,) [rad]) of one TSL (tolerances ``tol``,
    N = 1), and a record.

    A seed that meets the TSL within its tolerances and clears counts as it is; the IK
    aims at a hundredth of the tolerances and its answer counts when it is within them.  record: {"attempts", "best_position_error" [m], "best_orientation_error" [rad],
    "collisions": [descriptions of solutions that collide]}.
    """
    deadline = time.perf_counter() + budget_s
    found: list[np.ndarray] = []
    record = {"attempts": 0, "best_position_error": math.inf, "best_orientation_error": math.inf,
              "collisions": []}
    idle = 0
    for q0 in seeds:  # a seed (the design's own TSL values) that already meets the TSL and clears is a branch
        if motion._miss(chain.fk(q0), tol) is None and validator.is_valid(q0) \
                and all(np.max(np.abs(q0 - q)) > DISTINCT_RAD for q in found):
            found.append(np.asarray(q0, dtype=float))
    while time.perf_counter() < deadline and len(found) < MAX_BRANCHES and idle < IK_PATIENCE:
        k = record["attempts"]
        q0 = seeds[k] if k < len(seeds) else rng.uniform(chain.lower, chain.upper)
        res = solve_ik(chain, tol.position[0], seed_q=q0, tolerance=tol, time_budget_s=min(0.2, budget_s), rng=rng)
        record["attempts"] += 1
        idle += 1
        ep, eo = (float(e[0]) for e in tol.errors(chain.fk(res.q)[None]))  # [m], [rad] for every kind
        if ep + eo < record["best_position_error"] + record["best_orientation_error"]:
            record["best_position_error"], record["best_orientation_error"] = ep, eo
        if not tol.satisfied(chain.fk(res.q)[None])[0]:
            continue
        if not validator.is_valid(res.q):
            why = validator.clearance(res.q).describe(validator.margin)
            if len(record["collisions"]) < 3 and why not in record["collisions"]:
                record["collisions"].append(why)
            continue
        if all(np.max(np.abs(res.q - q)) > DISTINCT_RAD for q in found):
            found.append(res.q)
            idle = 0
    return found, record


def unreachable_reason(distance: float, arm_reach: float, record: dict, pos_tol: float, ori_tol: Optional[float],
                       budget_s: float) -> str:
    """Why a TSL has no collision-free IK solution, for the user (ori_tol None: position only)."""
    if distance > arm_reach + pos_tol:
        return (f"beyond the arm's reach: {distance:.3f} m from the base origin, the arm reaches at most "
                f"{arm_reach:.3f} m")
    if record["collisions"]:
        return "every IK solution within tolerance collides: " + "; ".join(record["collisions"])
    full = ori_tol is not None
    return (f"no IK solution within the tolerance{'s' if full else ''} ({pos_tol * 1e3:.1f} mm"
            + (f", {ori_tol:.4f} rad" if full else "") + f") in {record['attempts']} IK runs ({budget_s:g} s); best "
            f"position error {record['best_position_error'] * 1e3:.1f} mm"
            + (f", orientation error {record['best_orientation_error']:.4f} rad" if full else ""))


def choose_branches(branches: list[list[np.ndarray]]) -> list[Optional[int]]:
    """The branch index per TSL (None where there is none) minimizing the summed L2 joint
    distance between consecutive reachable TSLs (Viterbi over runs of reachable TSLs)."""
    choice: list[Optional[int]] = [None] * len(branches)
    k = 0
    while k < len(branches):
        if not branches[k]:
            k += 1
            continue
        run = [k]
        while run[-1] + 1 < len(branches) and branches[run[-1] + 1]:
            run.append(run[-1] + 1)
        cost = np.zeros(len(branches[run[0]]))
        back = []
        for a, b in zip(run[:-1], run[1:]):
            step = np.array([[np.linalg.norm(qb - qa) for qa in branches[a]] for qb in branches[b]])
            total = step + cost[None, :]
            back.append(np.argmin(total, axis=1))
            cost = total.min(axis=1)
        j = int(np.argmin(cost))
        for idx, t in zip(reversed(range(len(run))), reversed(run)):
            choice[t] = j
            if idx > 0:
                j = int(back[idx - 1][j])
        k = run[-1] + 1
    return choice


def _dense_recheck(validator: StateValidator, seg: dict) -> Optional[str]:
    """Re-check a timed segment's points densely; the reason if a state is invalid."""
    if not seg["points"]:
        return None
    q = np.array([p["q"] for p in seg["points"]])
    dense = densify(q, MAX_STEP)
    bad = validator.first_invalid(dense)
    seg["dense_check"] = {"states": int(len(dense)), "max_step_rad": MAX_STEP, "ok": bad < 0}
    if bad < 0:
        return None
    return f"dense re-check of the timed path: {validator.clearance(dense[bad]).describe(validator.margin)}"


def _plan_segment(k: int, validator, q_from: np.ndarray, goals: list[tuple[int, np.ndarray]], lim, cont,
                  spec: TaskSpec, names, vmax, dynamics=None) -> tuple[dict, Optional[int]]:
    """Plan segment k from ``q_from`` to the first goal branch that connects.

    goals : (branch index, q) in the order to try.  Returns (paths.json segment with
    ``goal_branch`` and ``branches_tried``, the connected branch index or None).
    """
    seg, reasons = {}, []
    for tries, (b, q_to) in enumerate(goals[:MAX_BRANCH_TRIES], start=1):
        res = plan(validator, q_from, q_to, lim, spec.planning.planner, spec.planning.time_budget_s,
                   seed=spec.seed + k, continuous=cont)
        seg = motion._segment_entry(k, res, names, vmax, spec.planning.acceleration_limit, validator,
                                    dynamics=dynamics)  # timed within the nominal torques
        seg["goal_branch"], seg["branches_tried"] = b, tries
        why = seg.get("reason") or _dense_recheck(validator, seg)
        if why is None:
            return seg, b
        reasons.append(f"to branch {b}: {why}")
        seg.update(points=[], reason=why)
        seg.pop("duration_s", None)
    seg["reason"] = "; ".join(reasons)
    return seg, None


def replan(spec: TaskSpec, result: dict, progress: Optional[Callable[[str, float, str], None]] = None) -> tuple[dict, str]:
    """Plan the stored arm of ``result`` through ``spec``'s task locations.

    spec : the design's spec with the new TSLs (and obstacles); result : the design's
    ``result.json``.  progress(stage, fraction, message) with stages :data:`STAGES`.
    Returns (the plan document, the paths.json text).
    """
    t0 = time.perf_counter()
    report = progress or (lambda stage, frac, msg: None)
    task = placed(prepare_task(spec), result.get("base_pose"))  # the base chosen in base_region
    comp = stored_arm(task, result)
    m, variants, cat = comp.as_built.mapping, comp.exported, comp.catalog
    report("ik", 0.0, "rebuilding the arm's collision geometry")
    pairs = composition.disabled_pairs(task, comp)
    attachments = motion.module_attachments(m, variants, cat, spec.link_width)
    self_pairs = motion.module_self_pairs(task, m, variants, cat, pairs)
    validator = motion.make_validator(task, m.dh, attachments, self_pairs)
    lim = motion.joint_limits_of(task, m.n)
    chain = Chain.from_dh(m.dh, lim, task.base)
    tg = task.targets
    rng = np.random.default_rng(spec.seed)
    seeds = [np.asarray(q, dtype=float) for q in comp.as_built.theta]
    arm_reach, origin = reach(m.dh), task.base[:3, 3]
    targets, branches = [], []
    N = len(tg.position)
    sources = spec.return_sources
    for k, p in enumerate(tg.position):
        distance = float(np.linalg.norm(p - origin))
        found, record = [], {"attempts": 0, "collisions": []}
        if sources[k] is not None:  # a return: the branches of the TSL it returns to
            found = branches[sources[k]]
        elif distance <= arm_reach + tg.tol_p[k]:  # else no IK can help
            found, record = ik_branches(chain, validator, tg.tol.at(k), seeds, rng)
        branches.append(found)
        entry = {"index": k, "reachable": bool(found), "branches": len(found), "ik_runs": record["attempts"],
                 "reason": None, "joint_values": None}
        if not found and sources[k] is not None:
            entry["reason"] = f"it returns to TSL {sources[k]}'s joint values, and TSL {sources[k]} is unreachable"
        elif not found:
            full = tg.rotation_or_none(k) is not None
            entry["reason"] = unreachable_reason(distance, arm_reach, record, tg.tol_p[k],
                                                 tg.tol_o[k] if full else None, IK_BUDGET_S)
        targets.append(entry)
        report("ik", (k + 1) / N, f"TSL {k}: {len(found)} collision-free IK branches" if found
               else f"TSL {k} unreachable")
    choice = choose_branches(branches)
    units = result["modules"].get("selected")
    vmax = velocity_limits(units if units else "H" * m.n,
                           {kind: act.no_load_speed_rpm for kind, act in cat.actuators.items()})
    names = [f"joint_{i + 1}" for i in range(m.n)]
    cont = is_full_turn(lim[:, 0], lim[:, 1])
    dynamics = motion.arm_dynamics(task, comp)
    segs = []
    for k in range(N - 1):
        report("planning", k / max(N - 1, 1), f"planning segment {k} -> {k + 1}")
        missing = [j for j in (k, k + 1) if choice[j] is None]
        if missing:
            segs.append({"from": k, "to": k + 1, "joint_names": names, "points": [],
                         "reason": f"not planned: TSL {missing[0]} is unreachable"})
            continue
        q_from = branches[k][choice[k]]
        order = sorted(range(len(branches[k + 1])), key=lambda b: (b != choice[k + 1],
                                                                   float(np.linalg.norm(branches[k + 1][b] - q_from))))
        back = sources[k + 1]  # a return goes to the branch its TSL connected, within the limits
        if back is not None:
            order = [choice[back]]
        seg, b = _plan_segment(k, validator, q_from, [(b, branches[k + 1][b]) for b in order], lim,
                               cont if back is None else np.zeros(m.n, bool), spec, names, vmax, dynamics)
        if back is not None:
            motion.mark_return(seg, back, branches[back][choice[back]])
        if b is not None or back is not None:  # a return stays on its TSL's branch, planned or not
            choice[k + 1] = b if back is None else choice[back]
        segs.append(seg)
    for t, c in zip(targets, choice):
        t["joint_values"] = None if c is None else branches[t["index"]][c].tolist()
    report("planning", 1.0, "planned")
    return _document(spec, targets, segs, vmax, attachments, self_pairs, time.perf_counter() - t0), \
        prefix_paths(json.dumps({"segments": segs}, indent=1), resolve_prefix(spec.name_prefix, spec.name))


def _document(spec: TaskSpec, targets: list[dict], segs: list[dict], vmax, attachments, self_pairs,
              seconds: float) -> dict:
    """The plan document (GET /plans/{id} ``result``, ``plan.json`` of the CLI)."""
    summary = [{"from": s["from"], "to": s["to"], "ok": "reason" not in s, "reason": s.get("reason"),
                "duration_s": s.get("duration_s"), "wrapped_joints": s.get("wrapped_joints", []),
                "goal_branch": s.get("goal_branch"), "dense_check": s.get("dense_check"),
                **({"returns_to": s["returns_to"]} if "returns_to" in s else {})} for s in segs]
    unreachable = [t["index"] for t in targets if not t["reachable"]]
    failed = [s for s in summary if not s["ok"]]
    if not unreachable and not failed:
        status, reason = "succeeded", f"every TSL reached and all {len(segs)} segments planned and re-checked"
    else:
        status = "infeasible"
        reason = "; ".join([f"TSL {t['index']} unreachable: {t['reason']}" for t in targets if not t["reachable"]]
                           + [f"segment {s['from']} -> {s['to']}: {s['reason']}" for s in failed
                              if not s["reason"].startswith("not planned: TSL")])
    return {"status": status, "reason": reason, "targets": targets, "unreachable": unreachable,
            "planning": {"ok": not failed and not unreachable, "planner": spec.planning.planner,
                         "segments": summary, "joint_values": [t["joint_values"] for t in targets],
                         "velocity_limits": vmax.tolist(),
                         "checked_geometry": f"link boxes + {len(attachments)} module cylinders; self collision "
                                             f"of {len(self_pairs)} body pairs (the SRDF's enabled pairs)"},
            "seconds": seconds}
