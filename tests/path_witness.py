"""Process-path tasks made from buildable witness arms (issue 22).

A path witness is a witness arm of tests/witness.py (twists on the catalog's port/slot
grid, lengths on 25 mm, accepted as built by the engine's own ``compose_modules`` with a
torque-feasible sequence) moving along a straight joint-space line

    q(s) = q_a + s (q_b - q_a),  s in [0, 1],

whose tool poses, sampled at ``poses`` equal steps of s with the witness's FK
(:meth:`engine.motion.chain.Chain.from_dh` ... ``.fk``), are the poses of one process path.
The task is the path alone: no TSL (``task_locations`` is empty; ``tsl_before=True`` puts one
TSL at q_a's tool pose before the path instead).  How it is made (:func:`path_witness_task`):

1. the arm and q_a: :func:`tests.witness.witness_task` with two configurations and no
   boxes (its buildability, "moved" and motion checks); q_b is q_a moved along the witness's
   own second configuration, scaled so that the largest joint change is a drawn 0.3-0.8 rad
   (clipped to the joint bounds);
2. the line: its tool path is at least ``MIN_TOOL_PATH`` long, the Jacobian's least singular
   value (6 x n for full poses, 3 x n for positions) stays above ``MIN_SINGULAR`` at every
   1-deg state (away from singularities), the as-built composition of the *path spec* (its
   rows are the path's samples, :mod:`engine.path_layout`) keeps the witness's table and
   joint values and has a torque-feasible sequence, the gravity torque of that sequence stays
   within ``GRAVITY_SHARE`` of every nominal torque at every 1-deg state (the rest is left to
   the followed motion's inertia), and every 1-deg state is valid for the engine's validator
   (link boxes, module geometry, SRDF self pairs);
3. boxes: ``obstacles`` boxes of side ``box`` beside the tool path (centred 0.06-0.2 m plus
   half a side off a point of it, perpendicular to it), each kept only when every 1-deg state
   of the line is valid with the safety margin raised to 2 x safety_margin + link_width
   (``make_validator`` on ``prepare_task(spec)``);
4. acceptance: the final spec (with the boxes) is composed again and the line re-validated,
   and the witness meets every path pose (FK at each pose's s: the engine's tolerance model,
   and independently the position distance and the geodesic angle against the tolerances) and
   the interpolated pose halfway between consecutive poses (what the follow checks at its
   steps' midpoints), all asserted.  (With ``stats``, the engine's own follow of the witness
   arm is run and reported too.)

Each pose has the task's ``position_tolerance`` (drawn in 1-2 mm) and, when ``oriented``, its
``orientation_rpy`` and ``orientation_tolerance`` (drawn in 0.01-0.02 rad).  The engine
designs its own arm for the task; the witness only proves that a buildable arm of n joints
does it, so the reported DoF should be <= n.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

import numpy as np
from scipy.spatial.transform import Rotation, Slerp

from modsynth.engine.motion.chain import Chain
from modsynth.engine.motion.planning import densify
from modsynth.engine.spec import TaskSpec
from modsynth.engine.task import base_matrix, prepare_task
from tests.known_arm import chain as dh_chain
from tests.witness import all_valid, arm_geometry, compose_at, not_as_built, witness_task

MIN_TOOL_PATH = 0.08  # [m] the shortest tool path of the line
MIN_SINGULAR = 0.03  # least singular value of the line's Jacobian (m/rad and 1 mixed for full poses)
GRAVITY_SHARE = 0.8  # |g(q)| / nominal at most, at every state of the line
JOINT_CHANGE = (0.3, 0.8)  # [rad] the largest joint change q_b - q_a


@dataclass(frozen=True)
class PathFamily:
    """A path witness family: an n-joint witness, ``poses`` poses (full when ``oriented``),
    ``obstacles`` boxes beside the path; witness links at most ``max_len`` [m]."""

    n: int
    poses: int = 300
    oriented: bool = True
    obstacles: int = 2
    max_len: Optional[float] = None

    def task(self, seed: int, stats: Optional[dict] = None):
        return path_witness_task(self.n, seed, self.poses, self.oriented, self.obstacles,
                                 max_len=self.max_len, stats=stats)


PATH_FAMILIES = {
    "path_3dof_oriented": PathFamily(3),
    "path_4dof_oriented": PathFamily(4),
    "path_3dof_position": PathFamily(3, oriented=False),
    "path_5dof_oriented": PathFamily(5, max_len=0.15),
}


def _default_max_len(n: int) -> float:
    return {5: 0.15, 6: 0.125}.get(n, 0.3)  # as tests/witness.py's LARGE_FAMILIES


def _path_spec(poses_T: np.ndarray, oriented: bool, tol_p: float, tol_o: float, boxes: list, seed: int,
               tsl_before: bool, margin: float = 0.005) -> TaskSpec:
    rpy = Rotation.from_matrix(poses_T[:, :3, :3]).as_euler("xyz")  # URDF rpy (extrinsic x, y, z)
    poses = []
    for T, r in zip(poses_T, rpy):
        p = {"position": T[:3, 3].tolist(), "position_tolerance": tol_p}
        if oriented:
            p.update(orientation_rpy=r.tolist(), orientation_tolerance=tol_o)
        poses.append(p)
    tsls = []
    if tsl_before:
        tsls = [{k: v for k, v in poses[0].items()}]
    return TaskSpec.model_validate({
        "name": "path_witness", "task_locations": tsls,
        "paths": [{"name": "witness_line", "poses": poses, "after": 0 if tsl_before else -1}],
        "obstacles": boxes, "safety_margin": margin, "seed": seed})


def _compose(spec: TaskSpec, dh: np.ndarray, line):
    """The engine's composition of ``spec``'s rows with the witness's joint values there
    (each path row at its pose's s, a TSL at s = 0); (comp, task, row joint values)."""
    task = prepare_task(spec)
    M = len(spec.paths[0].poses)
    Qr = np.array([line(0.0 if r[0] == "tsl" else r[2] / (M - 1)) for r in task.layout.rows])
    return compose_at(task, dh, Qr), task, Qr


def _rot_angle(Ra: np.ndarray, Rb: np.ndarray) -> np.ndarray:
    """Geodesic angles (K,) [rad] between rotations (K, 3, 3)."""
    c = (np.einsum("kij,kij->k", Ra, Rb) - 1.0) / 2.0
    return np.arccos(np.clip(c, -1.0, 1.0))


def witness_meets(spec: TaskSpec, chain: Chain, Q: np.ndarray, mid: Optional[np.ndarray] = None) -> tuple[float, float]:
    """Assert that the states Q (M, n) meet the M poses of ``spec``'s path (and, with ``mid``
    (M - 1, n), the poses interpolated halfway between consecutive ones); (the worst
    normalized error at the poses, at the midpoints)."""
    task = prepare_task(spec)
    tol = task.layout.tolerances[0]
    path = spec.paths[0]
    T = chain.fk_jacobian(Q)[0]
    e_p, e_o = tol.normalized(T)
    worst = float(np.max(np.maximum(e_p, e_o)))
    assert worst <= 1.0, f"the witness misses a path pose by the engine's model (normalized {worst:.3f})"
    # independently: distance and geodesic angle against each pose's tolerances
    P = np.array([p.position for p in path.poses])
    tp = np.array([p.position_tolerance for p in path.poses])
    dp = np.linalg.norm(T[:, :3, 3] - P, axis=1)
    assert np.all(dp <= tp), f"position error {dp.max():.2e} m"
    oriented = path.poses[0].orientation_rpy is not None
    if oriented:
        R = Rotation.from_euler("xyz", [p.orientation_rpy for p in path.poses]).as_matrix()
        to = np.array([p.orientation_tolerance for p in path.poses])
        do = _rot_angle(T[:, :3, :3], R)
        assert np.all(do <= to), f"orientation error {do.max():.2e} rad"
    worst_mid = 0.0
    if mid is not None:
        Tm = chain.fk_jacobian(mid)[0]
        Pm = 0.5 * (P[:-1] + P[1:])
        em = np.linalg.norm(Tm[:, :3, 3] - Pm, axis=1) / np.minimum(tp[:-1], tp[1:])
        if oriented:
            Rm = np.array([Slerp([0.0, 1.0], Rotation.from_matrix(R[[i, i + 1]]))([0.5]).as_matrix()[0]
                           for i in range(len(R) - 1)])
            em = np.maximum(em, _rot_angle(Tm[:, :3, :3], Rm) / np.minimum(to[:-1], to[1:]))
        worst_mid = float(em.max())
        assert worst_mid <= 1.0, f"the witness leaves the tolerance between poses (normalized {worst_mid:.3f})"
    return worst, worst_mid


def path_witness_task(n: int, seed: int, poses: int = 300, oriented: bool = True, obstacles: int = 2, *,
                      box: float = 0.08, max_len: Optional[float] = None, tsl_before: bool = False,
                      max_tries: int = 40, stats: Optional[dict] = None) -> tuple[TaskSpec, np.ndarray, np.ndarray]:
    """(spec, dh (n, 3), Q (poses, n)) of a one-path task that a buildable n-joint witness
    arm follows with the joint values Q, one row per path pose (module doc).

    max_len : the witness's longest a or d [m] (default 0.3, 0.15 for 5 joints, 0.125 for 6).
    tsl_before : one TSL at the path's first pose, the path after it (default: the path alone).
    stats : when given, filled with ``tries``, ``rejected`` (why: witness, length, singular,
        as-built, torque, moved, gravity, motion, boxes, final) and ``witness_follow``: the
        engine's own follow (engine.motion.follow) of the witness arm from Q[0] with the
        final validator ({ok, reason, max_normalized_error}; reported, not required)."""
    if not 200 <= poses <= 5000:
        raise ValueError("poses: 200..5000")
    max_len = _default_max_len(n) if max_len is None else max_len
    rng = np.random.default_rng([seed, n, poses, int(oriented), obstacles, 22])
    tol_p = float(np.round(rng.uniform(0.001, 0.002), 5))
    tol_o = float(np.round(rng.uniform(0.01, 0.02), 4))
    rejected: dict[str, int] = {}
    if stats is not None:
        stats.update(tries=0, rejected=rejected)

    def reject(why: str) -> None:
        rejected[why] = rejected.get(why, 0) + 1

    for k in range(max_tries):
        if stats is not None:
            stats["tries"] = k + 1
        try:
            spec0, dh, q = witness_task(n, 2, 1000 * seed + k, position_only=not oriented, n_boxes=0,
                                        max_len=max_len)
        except RuntimeError:
            reject("witness")
            continue
        lim = np.array(spec0.bounds.theta)
        q_a = q[0]
        d = q[1] - q[0]
        q_b = np.clip(q_a + d * rng.uniform(*JOINT_CHANGE) / np.abs(d).max(), lim[0], lim[1])
        chain = Chain.from_dh(dh, np.tile(lim, (n, 1)), base_matrix(spec0))
        assert np.allclose(chain.fk(q_a), dh_chain(dh, q_a)[-1], atol=1e-9)  # one DH convention

        def line(s: float) -> np.ndarray:
            return q_a + s * (q_b - q_a)

        dense = densify(np.array([q_a, q_b]))  # every 1 deg
        Td, Jd = chain.fk_jacobian(dense)
        if np.sum(np.linalg.norm(np.diff(Td[:, :3, 3], axis=0), axis=1)) < MIN_TOOL_PATH:
            reject("length")
            continue
        J = Jd if oriented else Jd[:, :3]
        if np.linalg.svd(J, compute_uv=False).min() < MIN_SINGULAR:
            reject("singular")
            continue
        S = np.linspace(0.0, 1.0, poses)
        Q = q_a + S[:, None] * (q_b - q_a)
        poses_T = chain.fk_jacobian(Q)[0]
        spec = _path_spec(poses_T, oriented, tol_p, tol_o, [], seed, tsl_before)
        comp, task, Qr = _compose(spec, dh, line)
        why = not_as_built(comp, dh, Qr)
        if why:
            reject(why)
            continue
        from modsynth.engine.motion.task_motion import arm_dynamics
        dyn = arm_dynamics(task, comp)
        if max(np.max(dyn.gravity_ratio(qq)) for qq in dense) > GRAVITY_SHARE:
            reject("gravity")
            continue
        geometry = arm_geometry(task, comp)
        if not all_valid(spec, dh, geometry, dense):
            reject("motion")
            continue
        # boxes beside the tool path, clear of the whole arm on the line by 2 delta + link width
        tips = Td[:, :3, 3]
        wide = 2 * spec.safety_margin + spec.link_width
        boxes: list[dict] = []
        for _ in range(80 * obstacles):
            if len(boxes) == obstacles:
                break
            i = int(rng.integers(1, len(tips) - 1))
            t = tips[i + 1] - tips[i - 1]
            t /= max(np.linalg.norm(t), 1e-12)
            u = rng.normal(size=3)
            u -= (u @ t) * t
            u /= max(np.linalg.norm(u), 1e-12)
            c = tips[i] + u * (rng.uniform(0.06, 0.2) + box / 2)
            b = {"type": "box", "name": f"beside_{len(boxes)}", "size": [box] * 3, "position": c.tolist(),
                 "rpy": [0.0, 0.0, 0.0]}
            trial = _path_spec(poses_T, oriented, tol_p, tol_o, boxes + [b], seed, tsl_before, margin=wide)
            if all_valid(trial, dh, geometry, dense):
                boxes.append(b)
        if len(boxes) < obstacles:
            reject("boxes")
            continue
        spec = _path_spec(poses_T, oriented, tol_p, tol_o, boxes, seed, tsl_before)
        comp, task, Qr = _compose(spec, dh, line)
        if not (comp.as_built.feasible and comp.selected is not None
                and np.allclose(comp.as_built.theta, Qr, atol=1e-6)
                and all_valid(spec, dh, arm_geometry(task, comp), dense)):
            reject("final")
            continue
        witness_meets(spec, chain, Q, 0.5 * (Q[:-1] + Q[1:]))
        if stats is not None:  # the engine's own follow of the witness (reported, not required)
            from modsynth.engine.motion import task_motion as motion
            from modsynth.engine.motion.follow import follow
            fol = follow(chain, motion.make_validator(task, dh, *arm_geometry(task, comp)), task.layout.tolerances[0],
                         Q[0], 0, poses - 1)
            stats["witness_follow"] = {"ok": fol.ok, "reason": fol.reason, "max_normalized_error": float(fol.error.max())}
        return spec, dh, Q
    raise RuntimeError(f"no path witness for n={n}, seed={seed}: rejected {rejected}")
