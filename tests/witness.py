"""Tasks made from buildable, movable witness arms.

A witness arm has every twist on the catalog grid (30 deg port steps where a != 0, 10
deg slot steps where a = 0, within the alpha bounds) and every length a multiple of
0.025 m.  Its N task configurations are joined by straight joint-space lines that stay
clear (obstacles and self, link boxes and module geometry, checked every 1 deg), and the
engine's own ``compose_modules`` accepts it as built with a torque-feasible sequence.
The TSLs are its tool poses (or positions) at the configurations; boxes are added that
clear every configuration on those lines by a wide margin.

The engine builds the witness (this is a task generator); the designs that come back
are re-checked apart from it (tests/job_reference.py).

``FAMILIES`` are bench/buildable.py's (and the tests'); ``LARGE_FAMILIES`` add the 5-
and 6-joint witnesses and the longer tours of bench/whole_job.py, with shorter links
(``max_len``) so that those arms stay within the catalog's torques.  Every family goes
through the same acceptance (:func:`witness_task`).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

import numpy as np

from modsynth.engine.spec import TaskSpec
from tests.known_arm import chain, rpy
from modsynth.engine.task import prepare_task

STEP = 0.025  # [m] length grid
PLACEMENT_MARGIN = 0.03  # [m] extra clearance of the added boxes from the witness motion


def _grid_arm(rng: np.random.Generator, n: int, max_len: float = 0.3) -> np.ndarray:
    """(n, 3) DH table on the catalog grid: a, d in {0} U [0.075, max_len] m, twists on the
    slot (a = 0) or port (a != 0) grid within +-90 deg.  (The default max_len draws
    exactly what it drew before the parameter existed.)"""
    top = int(round(max_len / STEP)) + 1  # exclusive bound of the length step count
    rows = []
    for i in range(n):
        a = 0.0 if rng.random() < 0.3 else STEP * rng.integers(3, top)
        d = 0.0 if (rng.random() < 0.4 and i > 0) else STEP * rng.integers(3, top)
        step = 30 if a else 10
        alpha = np.radians(step * rng.integers(-90 // step, 90 // step + 1))
        rows.append((a, alpha, d))
    return np.array(rows)


def _spec(dh, q, position_only: bool, boxes: list, seed: int, margin: float = 0.005) -> TaskSpec:
    tls = []
    for qq in q:
        T = chain(dh, qq)[-1]
        tls.append({"position": T[:3, 3].tolist(),
                    "orientation_rpy": None if position_only else rpy(T[:3, :3])})
    return TaskSpec.model_validate({"name": "witness", "task_locations": tls, "obstacles": boxes,
                                    "safety_margin": margin, "seed": seed})


def compose_at(task, dh: np.ndarray, q: np.ndarray):
    """The engine's composition of the prepared ``task`` for the arm ``dh`` (n, 3) at its
    rows' joint values q (N, n) [rad], as a synthesis result would hand it over."""
    from modsynth.engine import composition
    from modsynth.engine.synthesis.kinematics import dh_to_rows
    syn = {"status": "succeeded", "dof": len(dh), "dh": dh_to_rows(dh), "joint_values": q.tolist()}
    return composition.compose_modules(task, syn)


def not_as_built(comp, dh: np.ndarray, q: np.ndarray) -> Optional[str]:
    """Why the composition is not the witness itself ("as-built", "torque", "moved"), or None:
    the as-built arm meets the task, some sequence holds it, and the catalog kept its DH table
    and its joint values q (N, n) [rad]."""
    if not comp.as_built.feasible:
        return "as-built"
    if comp.selected is None:
        return "torque"
    if not (np.allclose(comp.as_built.mapping.dh, dh) and np.allclose(comp.as_built.theta, q, atol=1e-6)):
        return "moved"
    return None


def arm_geometry(task, comp) -> tuple[list, list]:
    """(module attachments, SRDF-enabled body pairs) of the composition's exported arm."""
    from modsynth.engine import composition
    from modsynth.engine.motion import task_motion as motion
    m = comp.as_built.mapping
    atts = motion.module_attachments(m, comp.exported, comp.catalog, task.spec.link_width)
    pairs = motion.module_self_pairs(task, m, comp.exported, comp.catalog, composition.disabled_pairs(task, comp))
    return atts, pairs


def all_valid(spec: TaskSpec, dh: np.ndarray, geometry: tuple[list, list], states: np.ndarray) -> bool:
    """Every state (K, n) [rad] is valid with the arm's whole geometry in ``spec``'s scene."""
    from modsynth.engine.motion import task_motion as motion
    return bool(motion.make_validator(prepare_task(spec), dh, *geometry).check_many(states).all())


def _motion_ok(spec: TaskSpec, dh: np.ndarray, geometry: tuple[list, list], q: np.ndarray) -> bool:
    """Every TSL configuration and every 1-deg state of the straight lines between
    consecutive ones is valid with the as-built arm's whole geometry."""
    from modsynth.engine.motion.planning import densify
    return all_valid(spec, dh, geometry, densify(q))


def witness_task(n: int, N: int, seed: int, position_only: bool = False, n_boxes: int = 4,
                 box: float = 0.08, max_tries: int = 400, max_len: float = 0.3,
                 reach_range: tuple[float, float] = (0.35, 0.9), stats: Optional[dict] = None):
    """(spec, dh (n, 3), q (N, n)) of a task that a buildable, movable n-DoF arm does.

    max_len : the longest a or d [m] of the witness (shorter links keep 5- and 6-joint
        arms within the catalog's torques); reach_range : the window [m] of sum |a| + |d|.
    stats : when given, filled with ``tries`` (arms drawn) and ``rejected`` (why each
        rejected try was rejected: reach, distinct, as-built (not feasible as
        built), torque (no torque-feasible sequence), moved (built off the witness's table
        or joint values), motion, boxes, final)."""
    rng = np.random.default_rng([seed, n, N, int(position_only), n_boxes])
    rejected: dict[str, int] = {}
    if stats is not None:
        stats.update(tries=0, rejected=rejected)

    def reject(why: str) -> None:
        rejected[why] = rejected.get(why, 0) + 1

    for k in range(max_tries):
        if stats is not None:
            stats["tries"] = k + 1
        dh = _grid_arm(rng, n, max_len)
        reach = float(np.sum(np.abs(dh[:, [0, 2]])))
        if not reach_range[0] <= reach <= reach_range[1]:
            reject("reach")
            continue
        q0 = rng.uniform(-np.pi, np.pi, n)
        # nearby configurations: the straight lines between them are short enough to clear
        q = np.clip(q0 + np.cumsum(rng.uniform(-1.0, 1.0, (N, n)), axis=0) * 0.8, -np.pi, np.pi)
        q[0] = q0
        tips = np.array([chain(dh, qq)[-1][:3, 3] for qq in q])
        if np.min([np.linalg.norm(tips[i] - tips[j]) for i in range(N) for j in range(i)]) < 0.08:
            reject("distinct")
            continue  # distinct TSLs
        spec = _spec(dh, q, position_only, [], seed)
        task = prepare_task(spec)
        comp = compose_at(task, dh, q)
        why = not_as_built(comp, dh, q)
        if why:
            reject(why)
            continue
        geometry = arm_geometry(task, comp)
        if not _motion_ok(spec, dh, geometry, q):
            reject("motion")
            continue
        boxes: list[dict] = []
        for _ in range(60 * n_boxes):
            if len(boxes) == n_boxes:
                break
            c = rng.uniform(-reach, reach, 3)
            b = {"type": "box", "size": [box] * 3, "position": c.tolist(), "rpy": [0.0, 0.0, 0.0]}
            if _motion_ok(_spec(dh, q, position_only, [b], seed, margin=0.005 + PLACEMENT_MARGIN), dh, geometry, q):
                boxes.append(b)
        if len(boxes) < n_boxes:
            reject("boxes")
            continue
        spec = _spec(dh, q, position_only, boxes, seed)
        task = prepare_task(spec)
        comp = compose_at(task, dh, q)
        if comp.as_built.feasible and comp.selected is not None and _motion_ok(spec, dh, arm_geometry(task, comp), q):
            return spec, dh, q
        reject("final")
    raise RuntimeError(f"no witness arm for n={n}, N={N}, seed={seed}")


FAMILIES = {  # name: (n, N, position_only, boxes)
    "3dof_3poses": (3, 3, False, 4),
    "4dof_4poses": (4, 4, False, 4),
    "4dof_5poses": (4, 5, False, 4),
    "2dof_4positions": (2, 4, True, 4),
    "3dof_3poses_cluttered": (3, 3, False, 12),
}


@dataclass(frozen=True)
class Family:
    """A witness family of bench/whole_job.py: N TSLs (full poses, or positions) from
    an n-DoF witness arm among ``boxes`` boxes of side ``box`` [m]; the witness's a and d
    are at most ``max_len`` [m] and sum to within ``reach_range`` [m]."""

    n: int
    N: int
    position_only: bool = False
    boxes: int = 4
    box: float = 0.08
    max_len: float = 0.3
    reach_range: tuple[float, float] = (0.35, 0.9)
    max_tries: int = 400

    def task(self, seed: int, stats: Optional[dict] = None):
        """(spec, dh, q) of this family's witness for ``seed`` (:func:`witness_task`)."""
        return witness_task(self.n, self.N, seed, self.position_only, self.boxes, self.box,
                            self.max_tries, self.max_len, self.reach_range, stats)


#: the families with 5- and 6-joint witnesses and more TSLs (issue 21)
LARGE_FAMILIES = {
    "5dof_5poses": Family(5, 5, max_len=0.15),
    "5dof_6poses": Family(5, 6, max_len=0.15),
    "6dof_6poses": Family(6, 6, max_len=0.125),
    "3dof_8positions": Family(3, 8, position_only=True),
    "5dof_4poses_14boxes": Family(5, 4, boxes=14, max_len=0.15),
}

#: every family: FAMILIES (as Family) and LARGE_FAMILIES
ALL_FAMILIES = {**{k: Family(n, N, p, b) for k, (n, N, p, b) in FAMILIES.items()}, **LARGE_FAMILIES}
