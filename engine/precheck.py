"""Say no quickly: bounds that refuse a task before any search, with the cause.

Each check is a *proof* that no arm within the spec can do the job, never a guess, so a
task that can be done is never refused (``tests/test_precheck.py`` runs them on the
bench's witness tasks):

* **a TSL inside an obstacle, or within delta of one.**  The tool point lies on the arm's
  checked geometry (the tool flange sits at the tool frame), so it must clear every
  obstacle by delta.  When every point of the TSL's position region (its tolerance ball,
  or the ball around its interval box) is nearer than delta to an obstacle (signed
  distance of the TSL + the region's radius < delta), no tool point within tolerance
  clears it.
* **a TSL beyond the longest arm.**  Each DH step moves the frame origin by d along the
  previous z axis and then by a along the new x axis, which is perpendicular to it, so an
  n-joint chain spans at most n sqrt(max a^2 + max d^2) from its base (the tool is the
  last frame's origin), whatever its twists and joint values; at the largest candidate
  DoF no arm within ``bounds`` reaches a TSL farther than that (plus its region's radius).
* **the base inside an obstacle.**  The first joint module is mounted at the base frame's
  origin; an origin strictly inside an obstacle (signed distance < 0) collides whatever
  the arm.  A base on a surface (distance 0) is not refused.

* **a TSL the catalog cannot hold.**  Joint 1's axis is the base frame's z axis z0, fixed by
  the base pose.  Gravity acts on a mass at p about that axis with the lever
  u . (p - o0), u = e_z x z0 (|u| the sine of the axis's tilt from vertical: an upright
  base carries no gravity torque at joint 1, and then this bound is 0).  With the tool
  at a TSL of lever L, joint k's module (k >= 2) sits at the DH origin o_(k-1), within
  span (n - k + 1) of the tool (span = sqrt(max a^2 + max d^2)), so its lever is at
  least L - |u| span (n - k + 1).  The mass model (:mod:`engine.modules.mass_model`, which
  the torque check uses) puts every module's mass at its joint's DH origin, every link's
  on the chain's segments and the payload at the tool (the flange within its thickness
  of it).  Where every module's bound is >= 0, every moving mass has a non-negative lever
  (a segment's lever is linear between its ends; joint 1's output casing is on the
  axis), so the torque joint 1 holds is at least
  g (payload + flange) (L - |u| t) + g sum_k m_min (L - |u| span (n - k + 1)), m_min the
  lightest joint module, t the flange's thickness.  When that exceeds the strongest
  actuator's nominal torque for every DoF candidate that reaches the TSL, no arm holds it.

* **a process wrench the catalog cannot hold.**  With an upright base (z0 vertical) gravity
  has no moment about joint 1's axis, so joint 1 holds exactly the wrench's share,
  z0 . ((p - o0) x f + tau), at a tool position p; within a pose's tolerance ball of radius
  r that is at least |z0 . ((p_nom - o0) x f + tau)| - r |f|, whatever the arm.  When it
  exceeds the strongest actuator's nominal torque at some pose of a path, no arm holds it.

With a ``base_region`` the reach bound measures from the region's nearest point, the base
check holds only for a base whose position the region fixes, and the torque bound is not
used (the base's axis and position move).

Signed distances are exact for box, sphere and cylinder obstacles; a mesh obstacle is
not used by these bounds (a triangle soup has no inside), which only makes them weaker.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

import numpy as np

from modsynth.engine.task import Task


@dataclass(frozen=True)
class Refusal:
    """Why a task cannot be done: ``check`` (the result check that fails: reach or
    clearance) and ``reason`` (names the TSL, the obstacle and the figures)."""

    check: str
    reason: str


def signed_distance(p: np.ndarray, shape: tuple, pose: np.ndarray) -> Optional[float]:
    """Signed distance [m] of the world point p (3,) to an obstacle (negative inside);
    None for a mesh.  shape : :func:`engine.synthesis.collision.obstacle_shape`; pose (4, 4)."""
    q = pose[:3, :3].T @ (np.asarray(p, float) - pose[:3, 3])
    kind, dims = shape
    if kind == "box":
        d = np.abs(q) - 0.5 * np.asarray(dims, float)
        return float(np.linalg.norm(np.maximum(d, 0.0)) + min(float(d.max()), 0.0))
    if kind == "sphere":
        return float(np.linalg.norm(q) - dims[0])
    if kind == "cylinder":
        r, length = dims
        d = np.array([np.hypot(q[0], q[1]) - r, abs(q[2]) - 0.5 * length])
        return float(np.linalg.norm(np.maximum(d, 0.0)) + min(float(d.max()), 0.0))
    return None


def max_reach(task: Task, n: int) -> float:
    """[m] the farthest an n-joint arm within ``bounds`` reaches from its base."""
    b = task.spec.bounds
    return n * float(np.hypot(max(abs(b.a[0]), abs(b.a[1])), max(abs(b.d[0]), abs(b.d[1]))))


def reach_refusal(task: Task, n: int) -> str:
    """A reason when some TSL is farther from the base than an n-joint arm reaches, else ''."""
    reach = max_reach(task, n)
    tg = task.targets
    near = task.base[:3, 3] if task.region is None else np.clip(tg.position, task.region[0, :3], task.region[1, :3])
    dist = np.linalg.norm(tg.position - near, axis=1)  # from the base, or the nearest base in its region
    j = int(np.argmax(dist - tg.tol_p))
    if dist[j] - tg.tol_p[j] > reach:
        where = "the base" if task.region is None else "every base position in base_region"
        return (f"{task.row_name(j)} is {dist[j]:.3f} m from {where}, but a {n}-DoF arm within the "
                f"bounds reaches at most {reach:.3f} m")
    return ""


def torque_refusal(task: Task) -> str:
    """A reason when joint 1 cannot hold the arm at some TSL (module doc), else ''."""
    spec, cat = task.spec, task.catalog
    if task.region is not None:
        return ""  # the base moves in its region: its axis and levers are not fixed, no bound
    z0, o0 = task.base[:3, 2], task.base[:3, 3]
    u = np.cross([0.0, 0.0, 1.0], z0)
    tilt = float(np.linalg.norm(u))
    if tilt < 1e-9:
        return ""
    b = spec.bounds
    span = float(np.hypot(max(abs(b.a[0]), abs(b.a[1])), max(abs(b.d[0]), abs(b.d[1]))))
    g = cat.gravity_m_s2.value
    m_min = min(cat.joint_module_mass(v) for v in cat.actuators)
    tip, thick = spec.payload_kg + cat.tool_flange.mass_kg.value, cat.tool_flange.thickness_m.value
    nominal = max(a.nominal_torque_nm for a in cat.actuators.values())
    tg = task.targets
    for j, p in enumerate(tg.position):
        dist = float(np.linalg.norm(p - o0))
        lever = abs(float(u @ (p - o0))) - tilt * tg.tol_p[j]
        bounds = []
        for n in spec.dof_candidates:
            if n * span < dist - tg.tol_p[j]:
                continue  # this DoF does not reach the TSL (the reach bound)
            levers = [lever - tilt * span * (n - k + 1) for k in range(2, n + 1)]
            if not np.isfinite(lever) or min(levers, default=lever) < 0.0:
                bounds = []
                break  # some part may lie behind the axis: no bound
            bounds.append(g * (tip * (lever - tilt * thick) + m_min * sum(levers)))
        if bounds and min(bounds) > nominal:
            return (f"{task.row_name(j)} is {lever:.3f} m out from joint 1's axis (the base's z axis, {np.degrees(np.arcsin(min(tilt, 1.0))):.1f} deg "
                    f"from vertical): any arm within the bounds that reaches it holds at least {min(bounds):.1f} N m "
                    f"of gravity torque at joint 1, more than the strongest actuator's nominal {nominal:.1f} N m")
    return ""


def wrench_refusal(task: Task) -> str:
    """A reason when joint 1 cannot hold a path's wrench at some pose (module doc), else ''."""
    if task.layout is None or task.region is not None:
        return ""
    z0, o0 = task.base[:3, 2], task.base[:3, 3]
    if np.linalg.norm(np.cross([0.0, 0.0, 1.0], z0)) > 1e-9:
        return ""  # a tilted base: gravity adds a moment about joint 1 of either sign
    cat = task.catalog
    nominal = max(a.nominal_torque_nm for a in cat.actuators.values())
    for i, path in enumerate(task.layout.paths):
        w = np.asarray(path.wrench_vector(), dtype=float)
        if not w.any():
            continue
        tol = task.layout.tolerances[i]
        moment = (np.cross(tol.position - o0, w[:3]) + w[3:]) @ z0
        need = np.abs(moment) - tol.reach_radius * np.linalg.norm(w[:3])
        k = int(np.argmax(need))
        if need[k] > nominal:
            return (f"path {i} pose {k} (at {np.round(tol.position[k], 4).tolist()} m): its wrench "
                    f"{w.tolist()} N, N m needs at least {need[k]:.1f} N m at joint 1 (about the base's z axis), "
                    f"whatever the arm, more than the strongest actuator's nominal {nominal:.1f} N m")
    return ""


def refusal(task: Task) -> Optional[Refusal]:
    """The first bound (module doc) that proves the task cannot be done, else None."""
    spec, scene = task.spec, task.scene
    delta = spec.safety_margin
    base = task.base[:3, 3]
    fixed = task.region is None or bool(np.all(task.region[0, :3] == task.region[1, :3]))
    for k, (shape, pose) in enumerate(zip(scene.shapes, scene.poses)):
        d = signed_distance(base, shape, pose) if fixed else None  # a base that moves may move out
        if d is not None and d < 0.0:
            return Refusal("clearance", f"the base (at {np.round(base, 4).tolist()} m) is inside "
                                        f"{scene.names[k]}: {-d:.4f} m deep")
    tg = task.targets
    for j, p in enumerate(tg.position):
        if not np.isfinite(tg.tol_p[j]):
            continue
        for k, (shape, pose) in enumerate(zip(scene.shapes, scene.poses)):
            d = signed_distance(p, shape, pose)
            if d is not None and d + tg.tol_p[j] < delta:
                where = f"inside {scene.names[k]} ({-d:.4f} m deep)" if d < 0 else \
                    f"{d:.4f} m from {scene.names[k]}"
                return Refusal("clearance", (
                    f"{task.row_name(j)} (at {np.round(p, 4).tolist()} m) is {where}: every tool position within its "
                    f"tolerance ({tg.tol_p[j]:.4f} m) is nearer than delta ({delta} m) to {scene.names[k]}, "
                    f"and the tool flange must clear it by delta"))
    n = max(spec.dof_candidates)
    why = reach_refusal(task, n)
    if why:
        return Refusal("reach", f"{why} (the largest DoF candidate; bounds a {list(spec.bounds.a)} m, "
                                f"d {list(spec.bounds.d)} m)")
    why = torque_refusal(task) or wrench_refusal(task)
    return Refusal("torque", why) if why else None
