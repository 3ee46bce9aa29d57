"""The motion of the task (the pipeline's planning stage): timed, collision-free motion between
consecutive TSLs.

:func:`plan_task` takes the designed arm (DH table), its joint values at the TSLs and
per-joint velocity limits and returns the ``planning`` block of ``result.json`` and the
text of ``paths.json``.  :func:`resolve_joint_values` re-solves TSL joint values that
miss their target (e.g. an as-built arm whose parameters moved) with the IK, keeping
only collision-free solutions.  :func:`run_stage` is the pipeline's "planning" stage
(both, with the module cylinders of :func:`module_attachments` and the units' speeds).
"""
from __future__ import annotations

import json
import time
from typing import Optional, Sequence

import numpy as np

from modsynth.engine.motion.dynamics import ArmDynamics, HeldValidator
from modsynth.engine.motion.chain import Chain
from modsynth.engine.motion.follow_stage import follow_segment
from modsynth.engine.motion.ik import solve_ik
from modsynth.engine.synthesis.kinematics import is_full_turn
from modsynth.engine.modules.mass_model import build_bodies, drawn_parts
from modsynth.engine.motion.planning import DEFAULT_PLANNER, PlanResult, plan
from modsynth.engine.motion.timing import DEFAULT_ACCELERATION, time_optimal, velocity_limits
from modsynth.engine.task import Task
from modsynth.engine.returns import tie_returns
from modsynth.engine.tolerance import Tolerances
from modsynth.engine.export.srdf import checked_body_pairs
from modsynth.engine.motion.validity import Attachment, StateValidator


PLAN_SHARE = 0.85  # planned states need at most this share of the nominal torques at rest
IK_BUDGET_S = 2.0  # [s] per TSL: the IK re-solve of joint values that miss or collide
RETURN_ATOL = 1e-9  # [rad] how far a return may end from the joint values it returns to
SEARCH_IK_BUDGET_S = 0.5  # [s] per TSL in the design search (run_stage's stop_on_failure)
# The design search's re-solve is also a count (the same design at any load): at most this
# many IK runs per TSL (the row's own seed, then random restarts), of at most
# SEARCH_IK_ATTEMPTS solver attempts each.  An arm with fewer joints than the TSL has
# constraints cannot reach the IK's aim (a hundredth of the tolerance), so every run
# used its whole 0.2 s: the paper case's two rejected designs spent 0.6 s each there,
# and on the bench's 26 tasks of seeds 0 and 1 that re-solve never found a clear row.
SEARCH_IK_RUNS = 4
SEARCH_IK_ATTEMPTS = 4


def make_validator(task: Task, dh: np.ndarray, attachments: Sequence[Attachment] = (),
                   self_pairs: Sequence[tuple[int, int]] = ()) -> StateValidator:
    """The FCL validator of arm ``dh`` (n, 3) in the spec's scene with its safety margin
    (attachments, self_pairs: see :class:`engine.motion.validity.StateValidator`)."""
    spec = task.spec
    scene = task.scene
    return StateValidator(dh, task.base, spec.link_width, scene, spec.safety_margin, scene.names,
                          attachments, self_pairs)


def module_self_pairs(task: Task, mapping, variants: Optional[str], catalog,
                      disabled: dict[tuple[str, str], str]) -> list[tuple[int, int]]:
    """The body pairs the composition's SRDF leaves enabled, for the validator's module
    self-collision check.  disabled : the SRDF's pairs
    (:func:`engine.composition.disabled_pairs`)."""
    spec = task.spec
    if variants is None:
        return []
    return checked_body_pairs(build_bodies(mapping, variants, catalog, spec.link_width, spec.payload_kg), disabled)


def arm_dynamics(task: Task, comp) -> Optional[ArmDynamics]:
    """The :class:`engine.motion.dynamics.ArmDynamics` of a composition's exported sequence
    (nominal-torque limits of the planning stage), or None without a composition."""
    spec = task.spec
    if comp is None or comp.exported is None:
        return None
    return ArmDynamics.of_composition(comp.as_built.mapping, comp.exported, comp.catalog, task.base,
                                      spec.link_width, spec.payload_kg)


def module_attachments(mapping, variants: Optional[str], catalog, link_width: float) -> list[Attachment]:
    """The joint modules' cylinders and the tool flange of a composition, as attachments.

    mapping : the as-built :class:`engine.modules.mapping.Mapping`; variants : e.g. "HLL"
    (None: no composition, no attachments); catalog : its :class:`engine.modules.catalog.Catalog`.
    The link modules are the link model's boxes already; the drawn cylinders are the
    URDF's other collision elements (body 0 = base_link, i = link_i, n + 1 = tool).
    """
    if variants is None:
        return []
    bodies = build_bodies(mapping, variants, catalog, link_width, 0.0)
    out = []
    for b, body in enumerate(bodies[:mapping.n + 2]):  # base_link, link_1..link_n, tool
        for k, part in enumerate(drawn_parts(body)):
            if part.shape[0] == "cylinder":
                out.append(Attachment(f"{body.name} {part.kind} {k} ({part.variant}, joint {part.joint})",
                                      b, part.shape, np.asarray(part.pose, dtype=float)))
    return out


def joint_limits_of(task: Task, n: int, limits: Optional[np.ndarray] = None) -> np.ndarray:
    """Joint limits (n, 2) [rad]: ``limits`` if given, else the spec's theta bounds."""
    spec = task.spec
    if limits is None:
        return np.tile(np.asarray(spec.bounds.theta, dtype=float), (n, 1))
    lim = np.asarray(limits, dtype=float)
    if lim.shape != (n, 2):
        raise ValueError(f"joint_limits must have shape ({n}, 2), got {lim.shape}")
    return lim


def resolve_joint_values(task: Task, dh: np.ndarray, joint_values: np.ndarray,
                         joint_limits: Optional[np.ndarray] = None, time_budget_s: float = IK_BUDGET_S,
                         seed: int = 0, attachments: Sequence[Attachment] = (),
                         self_pairs: Sequence[tuple[int, int]] = (),
                         stop_on_failure: bool = False) -> tuple[np.ndarray, list[str]]:
    """TSL joint values (N, n) [rad] that reach every TSL within tolerance and clear by delta.

    Rows that already do are kept; the others are re-solved by IK (seeded with the given
    row, then random restarts) until a collision-free solution is found or the per-TSL
    ``time_budget_s`` [s] runs out.  stop_on_failure : after the first TSL with no such
    solution the later TSLs are not re-solved (kept, and noted so): the design fails at
    that TSL whatever they give.  Returns (joint values, one note per TSL).
    """
    Q = np.array(joint_values, dtype=float)
    dh = np.asarray(dh, dtype=float)
    lim = joint_limits_of(task, len(dh), joint_limits)
    chain = Chain.from_dh(dh, lim, task.base)
    validator = make_validator(task, dh, attachments, self_pairs)
    tg = task.targets
    rng = np.random.default_rng(seed)
    notes: list[str] = []
    failed = False  # some TSL had no collision-free IK solution
    sources = task.spec.return_sources
    followed = task.layout.followed_rows() if task.layout is not None else set()
    for k in range(len(tg.position)):
        if sources[k] is not None:  # the joint values of an earlier TSL, resolved above
            Q[k] = Q[sources[k]]
            notes.append(f"the joint values of TSL {sources[k]} (returns_to)")
            continue
        if k in followed:  # a path's sample after its first: where the follow of the path gets to
            notes.append("set by the follow of its path")
            continue
        if stop_on_failure and failed:
            notes.append("not checked: an earlier TSL has no collision-free IK solution")
            continue
        problem = _miss(chain.fk(Q[k]), tg.tol.at(k))
        if problem is None and not validator.is_valid(Q[k]):
            problem = validator.clearance(Q[k]).describe(validator.margin)
        if problem is None:
            notes.append("kept")
            continue
        q = _valid_ik(chain, validator, tg.tol.at(k), Q[k], time_budget_s, rng,
                      **({"runs": SEARCH_IK_RUNS, "attempts": SEARCH_IK_ATTEMPTS} if stop_on_failure else {}))
        if q is None:
            notes.append(f"kept although {problem}: no collision-free IK solution within {time_budget_s:g} s")
            failed = True
            continue
        notes.append(f"re-solved by IK ({problem})")
        Q[k] = q
    return Q, notes


def _miss(T: np.ndarray, tol: Tolerances) -> Optional[str]:
    """How the tool pose T (4, 4) misses the TSL of ``tol`` (one TSL's tolerances), or None."""
    return tol.misses(T[None])[0]


def _valid_ik(chain, validator, tol: Tolerances, seed_q, budget, rng, runs: Optional[int] = None,
              attempts: int = 1000):
    """First collision-free IK answer within the TSL's tolerances ``tol`` (N = 1), or None.

    The IK aims at a hundredth of the tolerances (the arm should reach the TSL, not its
    tolerance's edge) and its best answer is taken if it is within the tolerances.
    Runs of :func:`solve_ik` (``seed_q``, then random restarts) until ``budget`` [s] is
    spent, or ``runs`` of them (None: no count) of at most ``attempts`` solver attempts each.
    """
    deadline = time.perf_counter() + budget
    q0 = seed_q
    k = 0
    while time.perf_counter() < deadline and (runs is None or k < runs):
        k += 1
        res = solve_ik(chain, tol.position[0], seed_q=q0, tolerance=tol, time_budget_s=min(0.2, budget), rng=rng,
                       max_attempts=attempts)
        if tol.satisfied(chain.fk(res.q)[None])[0] and validator.is_valid(res.q):
            return res.q
        q0 = rng.uniform(chain.lower, chain.upper)
    return None


def _held_share(validator, a: np.ndarray, b: np.ndarray):
    """The planning validator of the segment a -> b (n,) [rad]: with dynamics, the states
    held at rest by :data:`PLAN_SHARE` of the nominal torques, or by what the TSLs need."""
    if not isinstance(validator, HeldValidator):
        return validator
    need = max(float(np.max(validator.dynamics.gravity_ratio(q))) for q in (a, b))
    return validator.with_share(min(1.0, max(PLAN_SHARE, need)))


def _earlier_paths(segs: list[dict], path: np.ndarray) -> list[np.ndarray]:
    """The timed polylines of earlier segments between the same two states as ``path``
    (K, n), turned to run its way (a move back may retrace the move out)."""
    out = []
    if len(path) < 2:
        return out
    for s in segs:
        wp = s.get("timing") and s.get("timed_waypoints") and np.asarray(s["timed_waypoints"], dtype=float)
        if wp is None or wp is False or len(wp) < 2:
            continue
        for cand in (wp, wp[::-1]):
            if np.allclose(cand[[0, -1]], path[[0, -1]], rtol=0.0, atol=1e-9):
                out.append(cand)
    return out


def _segment_entry(k: int, res: PlanResult, names, vmax, amax, validator=None, dynamics=None,
                   recheck=None, alternatives=()) -> dict:
    seg = {"from": k, "to": k + 1, "joint_names": list(names), "points": [],
           "planner": res.planner, "planning_seconds": round(res.planning_seconds, 6),
           "length_rad": res.length_rad, "states_checked": res.states_checked}
    if not res.ok:
        seg["reason"] = res.reason
        return seg
    if res.wrapped:  # continuous joints that end a whole turn away from the TSL value
        seg["wrapped_joints"] = [names[j] for j in res.wrapped]
    tp = time_optimal(res.path, vmax, amax, validator=validator, dynamics=dynamics, recheck=recheck,
                      alternatives=alternatives)
    if tp.peak_torque_ratio is not None and tp.peak_torque_ratio > 1.0 + 1e-6:
        seg["reason"] = (f"the timed path needs {tp.peak_torque_ratio:.3f}x the nominal torque "
                         f"({tp.method}): not within the actuator limits")
    bad = -1 if recheck is None else recheck.first_invalid(tp.q)
    if bad >= 0:  # what is exported is what was checked: every timed sample keeps the margin
        seg["reason"] = (f"timed sample {bad} ({tp.method}) violates the geometry: "
                         f"{recheck.clearance(tp.q[bad]).describe(recheck.margin)}")
    seg["points"] = [{"t": float(ti), "q": qi.tolist(), "qd": vi.tolist(), "qdd": ai.tolist()}
                     for ti, qi, vi, ai in zip(tp.t, tp.q, tp.qd, tp.qdd)]
    seg["duration_s"], seg["timing"], seg["waypoints"] = tp.duration, tp.summary(), res.path.tolist()
    seg["timed_waypoints"] = tp.waypoints.tolist()
    return seg


def mark_return(seg: dict, back: int, q_back: np.ndarray) -> None:
    """Mark the segment into a returning TSL with the TSL it returns to, and fail it unless its
    last timed state is that TSL's joint values q_back (n,) [rad] (to RETURN_ATOL)."""
    seg["returns_to"] = back
    if "reason" in seg or not seg["points"]:
        return
    gap = float(np.max(np.abs(np.asarray(seg["points"][-1]["q"]) - q_back)))
    seg["return_gap_rad"] = gap
    if gap > RETURN_ATOL:
        seg["reason"] = f"ends {gap:.2e} rad from TSL {back}'s joint values, which it returns to"


def plan_task(task: Task, dh: np.ndarray, joint_values: np.ndarray, velocity_limits: np.ndarray,
              joint_limits: Optional[np.ndarray] = None, acceleration_limit=DEFAULT_ACCELERATION,
              planner: str = DEFAULT_PLANNER, time_budget_s: float = 5.0,
              joint_names: Optional[Sequence[str]] = None, seed: int = 0,
              continuous: Optional[Sequence[bool]] = None,
              attachments: Sequence[Attachment] = (),
              self_pairs: Sequence[tuple[int, int]] = (), dynamics=None,
              stop_on_failure: bool = False) -> tuple[dict, str]:
    """Plan and time the motion through the TSLs in order.

    dh : (n, 3) (a [m], alpha [rad], d [m]).  joint_values : (N, n) [rad], one row per TSL.
    velocity_limits : (n,) [rad/s].  joint_limits : (n, 2) [rad] (default: spec theta
    bounds).  acceleration_limit : scalar or (n,) [rad/s^2].  time_budget_s [s] per
    segment.  seed : OMPL seed of segment k is ``seed + k``.  continuous : (n,) bool, joints
    that may make full turns when no path exists within the limits (default: the joints
    whose limits span a whole turn); a segment that uses them lists ``wrapped_joints``,
    and its last point is the TSL value plus whole turns.  attachments : extra geometry
    (:func:`module_attachments`) checked against the obstacles; self_pairs : body pairs
    kept out of contact (:func:`module_self_pairs`).  dynamics : the arm's
    :class:`engine.motion.dynamics.ArmDynamics` (None: none): the path keeps to states the
    nominal torques hold at rest, the timing keeps within them, and a segment whose
    timed torques exceed them fails.  Each segment is timed by :func:`engine.motion.timing.time_optimal` (smoothed, TOPP-RA, rest
    to rest at the TSLs, re-checked at 1 deg).  stop_on_failure : segments after a
    failed one are not planned (their reason says so), and none is when a TSL's joint
    values collide.  Returns (the ``planning`` dict of
    result.json, the paths.json text).
    """
    spec = task.spec
    dh = np.asarray(dh, dtype=float)
    Q = np.atleast_2d(np.asarray(joint_values, dtype=float))
    sources = spec.return_sources if len(Q) == len(spec.task_locations) else [None] * len(Q)  # rows not TSLs
    Q = tie_returns(Q, sources)
    n = len(dh)
    if Q.shape[1] != n:
        raise ValueError(f"joint_values must have shape (N, {n}), got {Q.shape}")
    vmax = np.asarray(velocity_limits, dtype=float)
    if vmax.shape != (n,):
        raise ValueError(f"velocity_limits must have shape ({n},), got {vmax.shape}")
    names = list(joint_names) if joint_names is not None else [f"joint_{i + 1}" for i in range(n)]
    if len(names) != n:
        raise ValueError(f"joint_names must have {n} names, got {len(names)}")
    lim = joint_limits_of(task, n, joint_limits)
    validator = make_validator(task, dh, attachments, self_pairs)
    if dynamics is not None:  # plan only through states the actuators hold at rest
        validator = HeldValidator(validator, dynamics)
    cont = is_full_turn(lim[:, 0], lim[:, 1]) if continuous is None else np.asarray(continuous, bool)
    segs: list[dict] = []
    # stop_on_failure: an invalid TSL state fails the motion whatever is planned, so none is
    layout = task.layout if len(Q) == len(spec.task_locations) else None
    followed = layout.followed_rows() if layout is not None else set()  # set by the follow, not checked here
    bad = next((k for k, q in enumerate(Q) if k not in followed and not validator.is_valid(q)), None) \
        if stop_on_failure else None
    chain = Chain.from_dh(dh, lim, task.base) if layout is not None else None
    inner = validator.inner if isinstance(validator, HeldValidator) else validator  # the follow checks its torques
    k = 0
    while k < len(Q) - 1:
        fol = layout.follow_of(k) if layout is not None else None
        if bad is not None or (stop_on_failure and segs and "reason" in segs[-1]):
            why = (f"{task.row_name(bad)} is not a valid state ({validator.clearance(Q[bad]).describe(validator.margin)})"
                   if bad is not None else f"segment {segs[-1]['from']}->{segs[-1]['to']} failed")
            to = fol.rows[-1] if fol is not None else k + 1
            segs.append({"from": k, "to": to, "joint_names": names, "points": [], "reason": f"not planned: {why}",
                         **({"kind": "follow", "path": fol.path} if fol is not None else {})})
            k = to
            continue
        if fol is not None:  # a process path: followed through every pose, not planned
            seg, at_samples = follow_segment(task, chain, inner, dynamics, Q[k], fol, names, vmax,
                                             acceleration_limit)
            segs.append(seg)
            if at_samples is not None:
                Q[list(fol.rows)] = at_samples
            k = fol.rows[-1]
            continue
        held = _held_share(validator, Q[k], Q[k + 1])
        back = sources[k + 1]  # a return ends at the joint values themselves, not a whole turn away
        res = plan(held, Q[k], Q[k + 1], lim, planner, time_budget_s, seed=seed + k,
                   continuous=cont if back is None else np.zeros(n, bool))
        segs.append(_segment_entry(k, res, names, vmax, acceleration_limit, held, dynamics, validator,
                                   _earlier_paths(segs, res.path)))
        if back is not None:
            mark_return(segs[-1], back, Q[back])
        k += 1
    summary = [{"from": s["from"], "to": s["to"], "ok": "reason" not in s, "reason": s.get("reason"),
                **({"kind": "follow", "path": s["path"]} if s.get("kind") == "follow" else {}),
                "duration_s": s.get("duration_s"), "wrapped_joints": s.get("wrapped_joints", []),
                "timing": s.get("timing"), **({"returns_to": s["returns_to"]} if "returns_to" in s else {})}
               for s in segs]
    planning = {"ok": all(s["ok"] for s in summary), "planner": planner, "segments": summary,
                "joint_values": Q.tolist()}  # the followed paths' rows are where the follow put them
    # a dwell (CoBRA pause) at TSL k: the arm rests at its last point for that long before segment k
    waits = [{"tsl": k, "seconds": t.dwell_s} for k, t in enumerate(spec.task_locations) if t.dwell_s > 0]
    if waits:
        planning["waits"] = waits
    return planning, json.dumps({"segments": segs, **({"waits": waits} if waits else {})}, indent=1)




def run_stage(task: Task, dh: np.ndarray, joint_values: np.ndarray, units: Optional[str] = None,
              progress=None, planner: Optional[str] = None, time_budget_s: Optional[float] = None,
              joint_limits: Optional[np.ndarray] = None,
              joint_names: Optional[Sequence[str]] = None,
              attachments: Sequence[Attachment] = (),
              self_pairs: Sequence[tuple[int, int]] = (), dynamics=None,
              stop_on_failure: bool = False) -> tuple[dict, str]:
    """The pipeline's "planning" stage: re-solve TSL joint values if needed, then plan.

    units : "H"/"L" per joint (the module variants); None plans with the Heavy no-load
    speed on every joint, the slower of the two, so the timing never outruns hardware.
    The speeds are the no-load speeds of the spec's catalog (``spec.catalog`` over the
    default).
    planner, time_budget_s : default to ``spec.planning`` (as does the acceleration limit).
    progress : ``f(fraction, message)`` or None.  dynamics : see :func:`plan_task`.
    stop_on_failure : the design search's cheap mode: the TSL re-solve gets
    :data:`SEARCH_IK_BUDGET_S` per TSL and stops at the first TSL it cannot re-solve,
    and planning stops at the first failed segment (:func:`plan_task`).
    Returns (planning dict, paths.json text);
    the planning dict also carries the ``joint_values`` used and a note per TSL.
    """
    spec = task.spec
    dh = np.asarray(dh, dtype=float)
    n = len(dh)
    planner = planner or spec.planning.planner
    time_budget_s = time_budget_s or spec.planning.time_budget_s
    cat = task.catalog
    rpm = {kind: act.no_load_speed_rpm for kind, act in cat.actuators.items()}
    vmax = velocity_limits(units if units is not None else "H" * n, rpm)
    if progress:
        progress(0.0, "checking TSL joint values")
    Q, notes = resolve_joint_values(task, dh, joint_values, joint_limits, seed=spec.seed, attachments=attachments,
                                    self_pairs=self_pairs, stop_on_failure=stop_on_failure,
                                    time_budget_s=SEARCH_IK_BUDGET_S if stop_on_failure else IK_BUDGET_S)
    if progress:
        progress(0.1, f"planning {len(Q) - 1} segments with {planner}")
    planning, paths = plan_task(task, dh, Q, vmax, joint_limits, planner=planner, time_budget_s=time_budget_s,
                                joint_names=joint_names, seed=spec.seed, attachments=attachments,
                                self_pairs=self_pairs, dynamics=dynamics, stop_on_failure=stop_on_failure,
                                acceleration_limit=spec.planning.acceleration_limit)
    planning["tsl_notes"] = notes
    planning["velocity_limits"] = vmax.tolist()
    planning["checked_geometry"] = ("link boxes" + (f" + {len(attachments)} module cylinders" if attachments else "")
                                    + (f"; self collision of {len(self_pairs)} body pairs (the SRDF's enabled pairs)"
                                       if len(self_pairs) else ""))
    if progress:
        progress(1.0, "planned" if planning["ok"] else "some segments failed")
    return planning, paths
