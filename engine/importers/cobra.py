"""CoBRA task files (the Timor toolbox's benchmark, TU Munich) converted to a task spec.

:func:`convert_task` maps a task document to the raw task spec (a dict for
:class:`engine.spec.TaskSpec`); everything it does not support is refused with a
:class:`CobraError` naming the element (``goals[2] (ID '3', type 'follow')``), never
dropped.  Supported:

- goals ``reach`` and ``at`` (a TSL at ``goalPose.nominal``), ``returnTo`` (a TSL with
  ``returns_to``: the joint values of the goal ``returnToGoal`` names, or without it of the
  start, TSL 0, where the motion starts; repeated exactly, within Timor's epsilon 1e-4) and
  ``pause`` (``duration`` [s]: the
  previous TSL's ``dwell_s``) and ``follow`` (a ``paths`` entry after the TSL before it: the
  trajectory's poses with their tolerances, its ``t`` as the path's times, ``externalForce`` /
  ``externalTorque`` as its wrench, world frame only); ordered by ``allGoalsFulfilledInOrder`` (the goals it
  lists take the places they hold in the file, in its order; the others keep theirs);
- goal tolerances (:mod:`engine.importers.cobra_tolerance`, exact or refused): ``r_sph`` ->
  ``position_tolerance``, ``x``/``y``/``z`` (frames "nominal" and "world") ->
  ``position_intervals``, ``Theta_R`` -> ``orientation_tolerance``, ``N_x`` = ``N_y`` =
  [0, 0] (a free roll) -> ``tool_axis``; without a rotation bound the TSL is position
  only; a goal pose without tolerances gets the spec's defaults;
- constraints ``basePlacement`` (the nominal pose; a tolerance around it becomes the largest
  ``base_region`` inside it, :mod:`engine.importers.cobra_base`; a task without one gets a
  region around its goals, stated in the description), ``collisionFree``,
  ``selfCollisionFree``, ``joint`` (parts q, dq, ddq, tau: modsynth always holds the
  joint limits, speeds and nominal torques), ``allGoalsFulfilled`` (always required);
- obstacles' ``collision`` geometries: ``box`` {x, y, z}, ``cylinder`` {r, z},
  ``sphere`` {r}, ``mesh`` {file, scale}; each geometry's ``pose`` is its world pose
  (the obstacle's ``pose`` when the geometry has none).  ``visual`` geometry is not
  collision geometry and is not read.

Poses are 4x4 homogeneous matrices (m); header metadata (author, tags, date, time step)
goes into the description; any other key modsynth does not read is refused.  Mesh files
are read with trimesh (:mod:`engine.importers.mesh_files`).
"""
from __future__ import annotations

from typing import Any, Callable

import numpy as np

from modsynth.engine.importers.cobra_base import free_region, placement_region
from modsynth.engine.importers.cobra_tolerance import CobraError, bound_items, goal_tolerance
from modsynth.engine.synthesis.kinematics import rpy_from_matrix
from modsynth.engine.importers.mesh_files import MeshFileError, mesh_arrays

MEDIA_TYPE = "application/vnd.cobra.task+json"
GOALS = ("reach", "at", "returnTo", "pause", "follow")
GOAL_KEYS = {"reach": ("ID", "type", "goalPose"), "at": ("ID", "type", "goalPose"),
             "returnTo": ("ID", "type", "returnToGoal"), "pause": ("ID", "type", "duration"),
             "follow": ("ID", "type", "trajectory", "constraints", "externalForce", "externalTorque",
                        "forceTorqueReferenceFrame")}
CONSTRAINT_KEYS = {"basePlacement": ("type", "pose"), "joint": ("type", "parts"),
                   "allGoalsFulfilledInOrder": ("type", "order")}
GEOMETRY_PARAMETERS = {"box": ("x", "y", "z"), "cylinder": ("r", "z"), "sphere": ("r",), "mesh": ("file", "scale")}
OBSTACLE_KEYS = ("ID", "name", "pose", "collision", "visual", "acknowledgement")
CONSTRAINTS = ("basePlacement", "collisionFree", "selfCollisionFree", "joint", "allGoalsFulfilled",
               "allGoalsFulfilledInOrder")
JOINT_PARTS = ("q", "dq", "ddq", "tau")
GRAVITY = (0.0, 0.0, -9.81)
FREE_BASE_NOTE = ("The task has no basePlacement, so CoBRA leaves the base free: modsynth puts it on the floor "
                  "plane z = 0 in the box of the goals' x and y, at any yaw (base_region {region}).")


def convert_task(task: Any, read: Callable[[str, str], bytes]) -> dict:
    """The raw task spec (dict) of a CoBRA task document.

    read(file, where) -> bytes of a mesh file the task names (raise MeshFileError naming
    ``where`` when it cannot).  Raises CobraError naming the element it cannot convert.
    """
    if not isinstance(task, dict):
        raise CobraError(f"(task): a CoBRA task is a JSON object, got {type(task).__name__}")
    unknown = sorted(set(task) - {"header", "obstacles", "constraints", "goals"})
    if unknown:
        raise CobraError(f"{unknown[0]}: not a CoBRA task element modsynth reads "
                         "(it reads header, obstacles, constraints, goals)")
    header = _obj(task.get("header", {}), "header")
    notes: list[str] = []
    constraints = _list(task.get("constraints", []), "constraints")
    base, order = _constraints(constraints, notes)
    goals = _list(task.get("goals", []), "goals")
    paths: list[dict] = []
    tsls = _locations(goals, order, notes, paths)
    region = base.pop("region", None)
    if free_base(task) and (tsls or paths):  # CoBRA leaves the base free: a region, stated (FREE_BASE_NOTE)
        base, region = free_region([t["position"] for t in tsls if "position" in t]
                                   + [p["position"] for path in paths for p in path["poses"]])
        notes.append(FREE_BASE_NOTE.format(region=region))
    spec: dict[str, Any] = {"base_pose": base, "task_locations": tsls, **({"paths": paths} if paths else {}),
                            "obstacles": _obstacles(_list(task.get("obstacles", []), "obstacles"), read)}
    if region is not None:
        spec["base_region"] = region
    gravity = header.get("gravity")
    if gravity is not None and not (isinstance(gravity, list) and len(gravity) == 3
                                    and np.allclose(np.asarray(gravity, float), GRAVITY, atol=1e-6)):
        raise CobraError(f"header.gravity: modsynth designs for standard gravity {list(GRAVITY)} m/s^2, got {gravity}")
    ident = str(header.get("ID", header.get("taskName", "task")))
    spec["name"] = f"cobra-{ident.replace('/', '-')}"[:200]
    people = [header.get("author", []), header.get("affiliation", [])]
    by = ", ".join(str(a) for x in people for a in (x if isinstance(x, list) else [x]))
    spec["description"] = (f"CoBRA task {ident} ({header.get('taskName', ident)})" + (f", by {by}" if by else "")
                           + f"; converted by modsynth import-cobra.{''.join(' ' + n for n in notes)}")[:5000]
    return spec


def free_base(task: dict) -> bool:
    """Whether a CoBRA task (a converted one: its constraints are a list) leaves the base free:
    no ``basePlacement`` constraint."""
    return not any(isinstance(c, dict) and c.get("type") == "basePlacement" for c in task.get("constraints", []))


def _obj(v: Any, where: str) -> dict:
    if not isinstance(v, dict):
        raise CobraError(f"{where}: must be an object, got {type(v).__name__}")
    return v


def _keys(d: dict, allowed: tuple, where: str) -> None:
    """CobraError for a key of ``d`` modsynth does not read (it is never dropped silently)."""
    extra = sorted(set(d) - set(allowed))
    if extra:
        raise CobraError(f"{where}.{extra[0]}: not supported here (read: {', '.join(allowed)})")


def _list(v: Any, where: str) -> list:
    if not isinstance(v, list):
        raise CobraError(f"{where}: must be a list, got {type(v).__name__}")
    return v


def _pose(m: Any, where: str) -> tuple[list[float], list[float]]:
    """(position [m], URDF rpy [rad]) of a 4x4 homogeneous pose matrix."""
    try:
        T = np.asarray(m, dtype=float)
    except (TypeError, ValueError):
        T = np.zeros(0)
    if T.shape != (4, 4) or not np.all(np.isfinite(T)):
        raise CobraError(f"{where}: a pose must be a 4x4 matrix of finite numbers")
    R = T[:3, :3]
    if not np.allclose(T[3], [0, 0, 0, 1]) or not np.allclose(R @ R.T, np.eye(3), atol=1e-6) \
            or np.linalg.det(R) < 0:
        raise CobraError(f"{where}: not a rigid transform (last row [0, 0, 0, 1], a rotation block)")
    return T[:3, 3].tolist(), rpy_from_matrix(R).tolist()


def _label(g: dict, k: int, where: str = "goals") -> str:
    return f"{where}[{k}] (ID {g.get('ID')!r}, type {g.get('type')!r})"


def _constraints(items: list, notes: list[str]) -> tuple[dict, list]:
    """(base_pose, the ID order of allGoalsFulfilledInOrder or [])."""
    base, order = {"position": [0.0, 0.0, 0.0], "rpy": [0.0, 0.0, 0.0]}, []
    for k, c in enumerate(items):
        c = _obj(c, f"constraints[{k}]")
        kind = c.get("type")
        where = f"constraints[{k}] (type {kind!r})"
        if kind not in CONSTRAINTS:
            raise CobraError(f"{where}: constraint type {kind!r} is not supported "
                             f"(supported: {', '.join(CONSTRAINTS)})")
        _keys(c, CONSTRAINT_KEYS.get(kind, ("type",)), where)
        if kind == "basePlacement":
            pose = _obj(c.get("pose"), f"{where}.pose")
            _keys(pose, ("nominal", "toleranceProjection", "tolerance", "toleranceFrame"), f"{where}.pose")
            p, rpy = _pose(pose.get("nominal"), f"{where}.pose.nominal")
            base = {"position": p, "rpy": rpy}
            if pose.get("tolerance") or pose.get("toleranceProjection"):
                items = [x[:4] for x in bound_items(pose, f"{where}.pose")]
                region = placement_region(items, np.asarray(pose["nominal"], float), notes, f"{where}.pose")
                if region is not None:
                    base["region"] = region
        elif kind == "joint":
            bad = [x for x in _list(c.get("parts", []), f"{where}.parts") if x not in JOINT_PARTS]
            if bad:
                raise CobraError(f"{where}.parts: {bad[0]!r} is not supported (supported: {', '.join(JOINT_PARTS)})")
        elif kind == "allGoalsFulfilledInOrder":
            order = [str(i) for i in _list(c.get("order", []), f"{where}.order")]
    return base, order


def _ordered(goals: list, order: list) -> list[tuple[int, dict]]:
    """(file index, goal) in visiting order: the goals ``order`` lists fill the places
    they hold in the file, in the order's sequence; the others keep theirs."""
    ids = [str(_obj(g, f"goals[{k}]").get("ID")) for k, g in enumerate(goals)]
    missing = [i for i in order if i not in ids]
    if missing:
        raise CobraError(f"allGoalsFulfilledInOrder.order: no goal with ID {missing[0]!r}")
    if len(set(order)) != len(order):
        raise CobraError("allGoalsFulfilledInOrder.order: a goal ID is listed twice")
    slots = [k for k, i in enumerate(ids) if i in order]
    seq = list(enumerate(goals))
    for slot, gid in zip(slots, order):
        k = ids.index(gid)
        seq[slot] = (k, goals[k])
    return seq


def _tolerated_pose(pose: Any, where: str, notes: list[str]) -> dict:
    """The spec fields (position, orientation_rpy, tolerances) of a CoBRA tolerated pose."""
    pose = _obj(pose, where)
    _keys(pose, ("nominal", "toleranceProjection", "tolerance", "toleranceFrame"), where)
    p, rpy = _pose(pose.get("nominal"), f"{where}.nominal")
    tol, oriented, note = goal_tolerance(pose, where, np.asarray(pose["nominal"], float)[:3, :3])
    if note and note not in notes:
        notes.append(note)
    return {"position": p, "orientation_rpy": rpy if oriented else None, **tol}


def _follow(g: dict, where: str, after: int, notes: list[str]) -> dict:
    """The spec path of a follow goal: its trajectory's poses in order, the times of a timed
    trajectory (``t``, from its first), the external force and torque (world frame) as the wrench."""
    if _list(g.get("constraints", []), f"{where}.constraints"):
        raise CobraError(f"{where}.constraints: goal-level constraints are not supported")
    frame = g.get("forceTorqueReferenceFrame", "world")
    if frame != "world":
        raise CobraError(f"{where}.forceTorqueReferenceFrame: only 'world' is supported (as in Timor), got {frame!r}")
    traj = _obj(g.get("trajectory"), f"{where}.trajectory")
    _keys(traj, ("pose", "t"), f"{where}.trajectory")
    poses = [_tolerated_pose(P, f"{where}.trajectory.pose[{i}]", notes)
             for i, P in enumerate(_list(traj.get("pose"), f"{where}.trajectory.pose"))]
    path: dict[str, Any] = {"poses": poses, "after": after}
    t = traj.get("t")
    if t is not None:
        ts = [t * i for i in range(len(poses))] if isinstance(t, (int, float)) else _list(t, f"{where}.trajectory.t")
        if len(ts) != len(poses) or not all(isinstance(v, (int, float)) for v in ts):
            raise CobraError(f"{where}.trajectory.t: one time per pose ({len(poses)}), got {t!r}")
        path["times"] = [float(v) - float(ts[0]) for v in ts]
    wrench = {}
    for key, field in (("externalForce", "force"), ("externalTorque", "torque")):
        v = g.get(key)
        if v is not None:
            if not (isinstance(v, list) and len(v) == 3 and all(isinstance(c, (int, float)) for c in v)):
                raise CobraError(f"{where}.{key}: must be a list of 3 numbers (a constant force [N] or torque [N m])")
            wrench[field] = [float(c) for c in v]
    if wrench:
        path["wrench"] = wrench
    return path


def _locations(goals: list, order: list, notes: list[str], paths: list[dict]) -> list[dict]:
    """The TSLs of the goals in visiting order (a follow goal's path goes into ``paths``, after the TSL before it)."""
    index_of: dict[str, int] = {}  # goal ID -> its TSL's index
    out: list[dict] = []
    for k, g in _ordered(goals, order):
        kind, where = g.get("type"), _label(g, k)
        if kind not in GOALS:
            raise CobraError(f"{where}: goal type {kind!r} is not supported (supported: {', '.join(GOALS)})")
        _keys(g, GOAL_KEYS[kind], where)
        if kind == "follow":
            paths.append(_follow(g, where, len(out) - 1, notes))
            continue
        if kind in ("reach", "at"):
            tsl = _tolerated_pose(g.get("goalPose"), f"{where}.goalPose", notes)
        elif kind == "returnTo":  # the joint values at that goal, or at the start (TSL 0, where the motion starts)
            target = g.get("returnToGoal")
            if target is not None and str(target) not in index_of:
                raise CobraError(f"{where}.returnToGoal: {target!r} must name a reach or at goal "
                                 "visited before it")
            if not out:
                raise CobraError(f"{where}: a returnTo before any reach or at goal has no state to return to")
            tsl = {"returns_to": 0 if target is None else index_of[str(target)]}
        else:  # pause: a dwell at the previous TSL
            d = g.get("duration")
            if not isinstance(d, (int, float)) or not np.isfinite(d) or d < 0:
                raise CobraError(f"{where}.duration: must be a number of seconds >= 0, got {d!r}")
            if not out:
                raise CobraError(f"{where}: a pause before any reach or at goal has no pose to wait at")
            out[-1]["dwell_s"] = out[-1].get("dwell_s", 0.0) + float(d)
            continue
        index_of[str(g.get("ID"))] = len(out)
        out.append(dict(tsl))
    return out


def _geometry(geo: dict, where: str, read: Callable[[str, str], bytes]) -> dict:
    """The spec obstacle fields (without the pose) of one collision geometry."""
    kind = geo.get("type")
    par = _obj(geo.get("parameters", {}), f"{where}.parameters")

    def num(key: str) -> float:
        v = par.get(key)
        if not isinstance(v, (int, float)) or not np.isfinite(v) or v <= 0:
            raise CobraError(f"{where}.parameters.{key}: must be a positive number, got {v!r}")
        return float(v)

    _keys(par, GEOMETRY_PARAMETERS.get(kind, tuple(par)), f"{where}.parameters")
    if kind == "box":
        return {"type": "box", "size": [num("x"), num("y"), num("z")]}
    if kind == "cylinder":
        return {"type": "cylinder", "radius": num("r"), "length": num("z")}
    if kind == "sphere":
        return {"type": "sphere", "radius": num("r")}
    if kind == "mesh":
        name = par.get("file")
        if not isinstance(name, str) or not name:
            raise CobraError(f"{where}.parameters.file: must be a file name, got {name!r}")
        field = f"{where}.parameters.file"
        try:
            V, F = mesh_arrays(read(name, field), name, par.get("scale", 1.0), field)
        except MeshFileError as e:
            raise CobraError(str(e)) from None
        return {"type": "mesh", "vertices": V.tolist(), "faces": F.tolist()}
    raise CobraError(f"{where}: geometry type {kind!r} is not supported (supported: box, cylinder, sphere, mesh)")


def _obstacles(items: list, read: Callable[[str, str], bytes]) -> list[dict]:
    out = []
    for k, ob in enumerate(items):
        ob = _obj(ob, f"obstacles[{k}]")
        where = f"obstacles[{k}] (ID {ob.get('ID')!r})"
        _keys(ob, OBSTACLE_KEYS, where)
        geos = ob.get("collision", [])
        geos = [geos] if isinstance(geos, dict) else _list(geos, f"{where}.collision")
        if not geos:
            raise CobraError(f"{where}.collision: an obstacle without collision geometry cannot be checked")
        name = str(ob.get("name") or ob.get("ID") or f"obstacle {k}")
        for j, geo in enumerate(geos):
            gw = f"{where}.collision[{j}]"
            geo = _obj(geo, gw)
            _keys(geo, ("type", "parameters", "pose"), gw)
            pose = geo.get("pose", ob.get("pose"))
            if pose is None:
                p, rpy = [0.0, 0.0, 0.0], [0.0, 0.0, 0.0]
            else:
                p, rpy = _pose(pose, f"{gw}.pose")
            out.append({**_geometry(geo, gw, read), "name": name if len(geos) == 1 else f"{name} ({j})",
                        "position": p, "rpy": rpy})
    return out


OWN_FIELDS = ("base_pose", "task_locations", "obstacles")


def with_options(spec: dict, options: Any) -> dict:
    """The converted spec with design options added (a partial task spec: dof_candidates,
    bounds, link_width, time_limit_s, ...); they may not replace what the task defines."""
    options = _obj(options if options is not None else {}, "options")
    clash = [k for k in OWN_FIELDS if k in options]
    if clash:
        raise CobraError(f"options.{clash[0]}: defined by the CoBRA task, not an option")
    return {**spec, **options}
