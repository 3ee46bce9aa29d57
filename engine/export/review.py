"""What a stored design does along its motion, recomputed from its stored artifacts.

The viewer (:mod:`engine.export.viewer`) and the plots (:mod:`engine.export.plots`) read a design as
the service stores it: the spec, ``result.json`` and ``paths.json``.  From these this
module rebuilds the as-built arm with the engine's own code (the catalog mapping of the
as-built DH table, its bodies and joint-module cylinders, the FCL state validator) and
evaluates, along the planned motion: joint angles and interval velocities, the static
gravity torque at every joint, the exact clearances and the point of least clearance to
the obstacles; and per followed process path (paths.json's segments of kind "follow",
:class:`FollowView`) the tool's trace and its deviation from the path (the engine's FK of
the as-built DH table against the path's tolerance model, the pose interpolated at each
state's path parameter as :mod:`engine.motion.follow` tracks it) and the segment's torques.
A design whose planning failed has no motion: its "timeline" is then the TSL poses
themselves (``Timeline.is_path`` False), so every design gets its poses.
"""
from __future__ import annotations

import json
from dataclasses import dataclass, field
from typing import Mapping, Optional

import numpy as np

from modsynth.engine.modules.catalog import Catalog
from modsynth.engine.spec import TaskSpec
from modsynth.engine.synthesis.collision import fcl_signed, link_box
from modsynth.engine.modules.combinations import gravity_torques
from modsynth.engine.synthesis.kinematics import dh_from_rows, forward_kinematics
from modsynth.engine.synthesis.link_model import segments
from modsynth.engine.modules.mass_model import build_bodies
from modsynth.engine.modules.mapping import Mapping as ModuleMapping, map_dh
from modsynth.engine.motion.follow import path_targets
from modsynth.engine.motion.task_motion import make_validator, module_attachments
from modsynth.engine.task import Task, placed, prepare_task
from modsynth.engine.motion.validity import StateValidator

MAX_CLEARANCE_SAMPLES = 200  # exact clearances along the path: at most this many, then refined


@dataclass
class Timeline:
    """The motion as one time series, the planned segments back to back.

    t : (M,) [s] (for a design without a planned path: the TSL index 0..N-1);
    q : (M, n) [rad]; segment : (M,) index into ``segments`` (-1 for TSL poses);
    segments : paths.json's segments without points, each with its start ``t0`` [s];
    is_path : whether ``t`` is time along a planned path; pose : (M,) the path parameter of
    the states of a followed segment (its points' ``pose``), NaN elsewhere.
    """

    joint_names: list[str]
    t: np.ndarray
    q: np.ndarray
    segment: np.ndarray
    segments: list[dict]
    is_path: bool
    pose: Optional[np.ndarray] = None


@dataclass
class Arm:
    """The as-built arm: DH table (n, 3), base pose (4, 4), catalog mapping and variants."""

    dh: np.ndarray
    base: np.ndarray
    mapping: ModuleMapping
    variants: str
    catalog: Catalog
    validator: StateValidator


@dataclass
class LeastClearance:
    """The smallest exact clearance to an obstacle [m] over the evaluated states.

    at : index into the timeline; t [s] (or TSL index); q (n,) [rad]; what : the part of
    the arm (a link segment or a module cylinder); obstacle : its name; on_arm, on_obstacle :
    (3,) world witness points [m] (equal when touching).
    """

    value: float
    at: int
    t: float
    q: np.ndarray
    what: str
    obstacle: str
    on_arm: np.ndarray
    on_obstacle: np.ndarray


@dataclass
class FollowView:
    """One followed process path (a paths.json segment of kind "follow" with points).

    segment : its index in ``Timeline.segments``; path : the spec's path index; at : (K,)
    timeline indices of its states; t : (K,) [s] timeline time; pose : (K,) path parameter
    (pose index, fractional between poses); trace : (K, 3) [m] tool positions (FK);
    position_error : (K,) [m] tool distance from the path pose at ``pose`` (position
    interpolated linearly, rotation by slerp); orientation_error : (K,) [rad] its geodesic
    (or tool-axis) angle, 0 where the pose has no orientation; normalized : (K,) the
    normalized tolerance error (max of position and orientation; <= 1 within);
    torques : (K, n) [N m] paths.json's ``torques_nm`` (gravity + inertia - J^T w; None when
    not computed); wrench : (6,) [N, N m]; oriented : whether any pose has an orientation;
    position_tolerance (K,) [m], orientation_tolerance (K,) [rad]: the tolerance scales there.
    """

    segment: int
    path: int
    at: np.ndarray
    t: np.ndarray
    pose: np.ndarray
    trace: np.ndarray
    position_error: np.ndarray
    orientation_error: np.ndarray
    normalized: np.ndarray
    torques: Optional[np.ndarray]
    wrench: np.ndarray
    oriented: bool
    position_tolerance: np.ndarray
    orientation_tolerance: np.ndarray


@dataclass
class Review:
    """Everything the viewer and the plots show of one design (see the module docstring)."""

    spec: TaskSpec
    result: Optional[dict]
    timeline: Optional[Timeline]
    arm: Optional[Arm]
    velocity: Optional[np.ndarray] = None  # (M - 1, n) [rad/s] over each interval
    velocity_limits: Optional[np.ndarray] = None  # (n,) [rad/s]
    torques: Optional[np.ndarray] = None  # (M, n) [N m]
    nominal_torque: Optional[np.ndarray] = None  # (n,) [N m]
    max_torque: Optional[np.ndarray] = None  # (n,) [N m]
    clearance_at: Optional[np.ndarray] = None  # (K,) timeline indices where clearances were evaluated
    obstacle_clearance: Optional[np.ndarray] = None  # (K,) [m]
    self_clearance: Optional[np.ndarray] = None  # (K,) [m]
    least: Optional[LeastClearance] = None
    tool_trace: Optional[np.ndarray] = None  # (M, 3) [m] tool origin in the world
    task: Optional[Task] = None  # the prepared task (None without a result)
    follows: list[FollowView] = field(default_factory=list)  # the followed process paths


def row_names(rv: Review) -> list[str]:
    """The name of each row of the prepared task (its TSLs and path samples in visiting
    order): "TSL k" (k in the user's ``task_locations``) or "path p pose i"."""
    if rv.task is None or rv.task.layout is None:
        return [f"TSL {k}" for k in range(len(rv.spec.task_locations))]
    return [rv.task.row_name(j) for j in range(len(rv.task.layout.rows))]


def tsl_rows(rv: Review) -> list[int]:
    """The row of each of the user's TSLs (``spec.task_locations``) in the prepared task."""
    rows = rv.task.layout.rows if rv.task is not None and rv.task.layout is not None else None
    if rows is None:
        return list(range(len(rv.spec.task_locations)))
    at = {r[1]: i for i, r in enumerate(rows) if r[0] == "tsl"}
    return [at[k] for k in range(len(rv.spec.task_locations))]


def tsl_joint_values(result: dict) -> Optional[list]:
    """The TSL joint values the paths start and end at: the planning stage's, else the
    as-built ones, else the synthesis' (None without any)."""
    for src in (result.get("planning") or {}, result.get("as_built") or {}, result):
        if src.get("joint_values"):
            return src["joint_values"]
    return None


def timeline(paths: Optional[dict], result: dict) -> Optional[Timeline]:
    """The planned segments of ``paths`` (paths.json) back to back; without any planned
    point, the TSL poses of ``result``; None when there are neither."""
    segs, ts, qs, idx, poses, names, t0 = [], [], [], [], [], None, 0.0
    for k, s in enumerate((paths or {}).get("segments", [])):
        names = names or s.get("joint_names")
        pts = s.get("points") or []
        segs.append({**{key: v for key, v in s.items() if key != "points"}, "t0": t0, "ok": bool(pts)})
        if not pts:
            continue
        t = np.array([p["t"] for p in pts], dtype=float)
        ts.append(t0 + t)
        qs.append(np.array([p["q"] for p in pts], dtype=float))
        idx.append(np.full(len(t), k))
        poses.append(np.array([p.get("pose", np.nan) for p in pts], dtype=float))
        t0 += float(t[-1])
    if ts:
        return Timeline(list(names), np.concatenate(ts), np.vstack(qs), np.concatenate(idx), segs, True,
                        np.concatenate(poses))
    q = tsl_joint_values(result)
    if not q:
        return None
    q = np.atleast_2d(np.asarray(q, dtype=float))
    names = names or [f"joint_{i + 1}" for i in range(q.shape[1])]
    return Timeline(list(names), np.arange(len(q), dtype=float), q, np.full(len(q), -1), segs, False)


def as_built_arm(task: Task, result: dict) -> Optional[Arm]:
    """The exported arm of ``result`` (its as-built DH table mapped to the catalog again,
    which is idempotent on a snapped table), or None when the design has none."""
    built, mods = result.get("as_built") or {}, result.get("modules") or {}
    if not built.get("dh") or not mods.get("exported"):
        return None
    spec, cat = task.spec, task.catalog
    dh = dh_from_rows(built["dh"])
    mapping = map_dh(dh, cat, spec.bounds)
    variants = mods["exported"]
    attachments = module_attachments(mapping, variants, cat, spec.link_width)
    return Arm(dh, task.base, mapping, variants, cat, make_validator(task, dh, attachments))


def review_design(spec: dict | TaskSpec, result: Optional[dict], artifacts: Mapping[str, str],
                  task: Optional[Task] = None) -> Review:
    """Evaluate a stored design.  spec : the task spec (dict or model); result :
    result.json (None for a job that ended without one); artifacts : file name -> text
    (``paths.json`` is used when present); task : the design's prepared task when the
    caller has it (the CLI, right after the pipeline), else it is prepared here."""
    spec = spec if isinstance(spec, TaskSpec) else TaskSpec.model_validate(spec)
    if not result:
        return Review(spec, result, None, None)
    paths = json.loads(artifacts["paths.json"]) if artifacts.get("paths.json") else None
    tl = timeline(paths, result)
    task = placed(task or prepare_task(spec), result.get("base_pose"))  # the base chosen in base_region
    arm = as_built_arm(task, result)
    rv = Review(spec, result, tl, arm, task=task)
    if tl is None or arm is None or tl.q.shape[1] != len(arm.dh):
        return rv
    n = len(arm.dh)
    if tl.is_path and len(tl.t) > 1:
        dt = np.diff(tl.t)
        same = tl.segment[1:] == tl.segment[:-1]
        with np.errstate(divide="ignore", invalid="ignore"):
            v = np.diff(tl.q, axis=0) / dt[:, None]
        v[~same | (dt <= 0)] = np.nan  # no velocity across a segment boundary
        rv.velocity = v
    vl = (result.get("planning") or {}).get("velocity_limits")
    rv.velocity_limits = np.asarray(vl, dtype=float) if vl else None
    bodies = build_bodies(arm.mapping, arm.variants, arm.catalog, spec.link_width, spec.payload_kg)
    rv.torques = gravity_torques(bodies, arm.dh, tl.q, arm.base, arm.catalog.gravity_m_s2.value)
    rv.nominal_torque = np.array([arm.catalog.actuators[u].nominal_torque_nm for u in arm.variants])
    rv.max_torque = np.array([arm.catalog.actuators[u].max_torque_nm for u in arm.variants])
    tool = forward_kinematics(arm.dh, tl.q, arm.base)[:, n]  # (M, 4, 4)
    rv.tool_trace = tool[:, :3, 3]
    rv.follows = _follows(rv, tool)
    _clearances(rv)
    return rv


def _follows(rv: Review, tool: np.ndarray) -> list[FollowView]:
    """The :class:`FollowView` of every followed segment with points; tool : (M, 4, 4) the
    tool poses of the timeline's states."""
    tl, task, out = rv.timeline, rv.task, []
    if task is None or task.layout is None:
        return out
    for k, seg in enumerate(tl.segments):
        at = np.flatnonzero(tl.segment == k)
        if seg.get("kind") != "follow" or not len(at):
            continue
        p = int(seg["path"])
        s = tl.pose[at]
        target = path_targets(task.layout.tolerances[p], s)
        T = tool[at]
        ep, eo = target.errors(T)
        e_p, e_o = target.normalized(T)
        tau = seg.get("torques_nm")
        tau = np.asarray(tau, dtype=float) if tau is not None and len(tau) == len(at) else None
        out.append(FollowView(k, p, at, tl.t[at], s, T[:, :3, 3], ep, eo, np.maximum(e_p, e_o), tau,
                              np.asarray(seg.get("wrench") or [0.0] * 6, dtype=float), bool(target.oriented.any()),
                              target.scale_p, target.angle))
    return out


def _clearances(rv: Review) -> None:
    """Exact clearances at up to :data:`MAX_CLEARANCE_SAMPLES` evenly spread timeline
    states, refined at full resolution between the samples around the smallest, and the
    witness points of the least obstacle clearance."""
    tl, v = rv.timeline, rv.arm.validator
    M = len(tl.t)
    stride = max(1, int(np.ceil(M / MAX_CLEARANCE_SAMPLES)))
    at = sorted(set(range(0, M, stride)) | {M - 1})
    cl = {i: v.clearance(tl.q[i]) for i in at}
    if stride > 1:
        k = min(cl, key=lambda i: cl[i].obstacle)
        for i in range(max(0, k - stride + 1), min(M, k + stride)):
            cl.setdefault(i, v.clearance(tl.q[i]))
    order = sorted(cl)
    rv.clearance_at = np.array(order)
    rv.obstacle_clearance = np.array([cl[i].obstacle for i in order])
    rv.self_clearance = np.array([cl[i].self_ for i in order])
    if not np.isfinite(rv.obstacle_clearance).any():
        return
    k = order[int(np.argmin(rv.obstacle_clearance))]
    c = cl[k]
    on_arm, on_obstacle, what = _witness(rv.arm, tl.q[k], c.link, c.part, c.obstacle_name)
    rv.least = LeastClearance(float(c.obstacle), int(k), float(tl.t[k]), tl.q[k].copy(), what,
                              c.obstacle_name, on_arm, on_obstacle)


def _witness(arm: Arm, q: np.ndarray, link: Optional[int], part: Optional[str],
             obstacle: str) -> tuple[np.ndarray, np.ndarray, str]:
    """World witness points (on the arm, on the obstacle) [m] of the clearance between
    link segment ``link`` (or attachment ``part``) at q (n,) and the named obstacle."""
    import fcl

    v = arm.validator
    ob = v.scene.fcl_objects[v.obstacle_names.index(obstacle)]
    if part is None:
        seg = segments(arm.dh, forward_kinematics(arm.dh, q, arm.base))
        body, what = link_box(seg, 0, link, v.width), f"link segment {link}"
    else:
        k = next(i for i, a in enumerate(v.attachments) if a.name == part)
        rot, cen = v.poses(np.asarray(q, dtype=float)[None])
        g = 2 * len(arm.dh) + k
        body = fcl.CollisionObject(v.attachments[k].geometry(), fcl.Transform(rot[0, g], cen[0, g]))
        what = part
    d, p, normal = fcl_signed(body, ob)
    return p, p - d * normal if d > 0 else p.copy(), what
