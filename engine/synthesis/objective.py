"""The inner problem of the synthesis: pose residuals and clearance constraints with
exact (analytic) Jacobians.

Design vector (the paper's (3 + N) n variables), full layout::

    x = [a_1..a_n, alpha_1..alpha_n, d_1..d_n, theta_11..theta_1n, ..., theta_N1..theta_Nn]

and, when the base may move in ``base_region`` (:func:`make_problem` ``with_base``), its
[x, y, z, yaw] after them: four more elementary motions that precede every joint.

Units: a, d in m; alpha, theta in rad.  A subset of entries may be held fixed
(``free`` mask); the solvers see only the free entries z = x[free].

Residuals (per TSL j, normalized by its tolerances; :mod:`engine.tolerance`):
``S_j (p_j - p_dj) - c_j`` (3: ``(p_j - p_dj) / tol_p_j`` for the default sphere) and the
chordal ``W_j * vec(R_j - R_dj)`` (9: ``/ (sqrt(2) tol_o_j)`` for the default geodesic, of
norm 2 sin(phi_j / 2) / tol_o_j; only the tool axis column for a free roll).  The chordal
form is smooth everywhere (the log map is not, at pi), so Gauss-Newton behaves from far
starts; feasibility and the reported errors always use the tolerance model's exact tests.

Constraints (all >= 0): conservative capsule clearance minus the safety margin delta,
for every segment-obstacle pair at every TSL and every candidate self pair
(degenerate segments and inactive pairs give a constant 1, as they have no box).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from modsynth.engine.parallel import check_abort
from modsynth.engine.task import Task, base_pose_at
from modsynth.engine.synthesis.collision import Scene, segment_box_distances, segment_mesh_distances, segment_segment
from modsynth.engine.synthesis.kinematics import (cross, elementary_screws, forward_kinematics, normal_velocities,
                                                  point_velocities, pose_matrix)
from modsynth.engine.synthesis.link_model import active_pair_mask, candidate_pairs, segments
from modsynth.engine.tolerance import Tolerances


#: the continuity term between consecutive samples of a process path: each joint may change by
#: STEP_FREE_RAD + STEP_FREE_RAD_PER_M x the samples' distance [m] at no cost, and each STEP_SCALE_RAD
#: beyond costs as much as a TSL error at its tolerance's edge (a jump between IK branches costs; the
#: followed path, engine/motion/follow.py, proves the continuity)
STEP_FREE_RAD, STEP_FREE_RAD_PER_M, STEP_SCALE_RAD = 0.35, 3.0, 0.1


@dataclass(frozen=True)
class Problem:
    """Everything the inner solver needs for one DoF n.

    p_target (N, 3) [m]; R_target (N, 3, 3); has_ori (N,) bool; tol_p (N,) [m] a
    position scale, tol_o (N,) [rad]; tol the tolerance model of the TSLs;
    lo, hi (3n + nN,) bounds of the full design vector; radius [m] of the capsule
    that circumscribes a link box; delta [m] safety margin.
    """

    n: int
    N: int
    base: np.ndarray
    p_target: np.ndarray
    R_target: np.ndarray
    has_ori: np.ndarray
    tol_p: np.ndarray
    tol_o: np.ndarray
    tol: Tolerances
    lo: np.ndarray
    hi: np.ndarray
    width: float
    radius: float
    delta: float
    scene: Scene
    nb: int = 0  # 4 when the base pose is a variable too: [x, y, z, yaw] after the thetas
    steps: np.ndarray = field(default_factory=lambda: np.zeros((0, 2), int))  # (P, 2) rows of consecutive path samples
    step_dead: np.ndarray = field(default_factory=lambda: np.zeros(0))  # (P,) [rad] joint change free of cost
    base_rp: tuple[float, float] = (0.0, 0.0)  # [rad] the base's fixed roll and pitch

    @property
    def nx(self) -> int:
        return (3 + self.N) * self.n + self.nb

    def base_at(self, x: np.ndarray) -> np.ndarray:
        """World pose (4, 4) of the base at design vector x (the fixed base without base variables)."""
        if not self.nb:
            return self.base
        return pose_matrix(**base_pose_at(self.base_rp, x[-self.nb:]))


def make_problem(task: Task, n: int, with_base: bool = False) -> Problem:
    """The inner problem of ``task`` for an n-joint arm (its targets, bounds and scene as
    prepared; nothing is rebuilt).  with_base : the base's [x, y, z, yaw] are variables
    within ``task.region`` (the last 4 entries of x; entries the region fixes have lo = hi)."""
    spec, tg, b = task.spec, task.targets, task.bounds
    N = len(tg.position)
    lo = np.concatenate([np.full(n, b[0, 0]), np.full(n, b[1, 0]), np.full(n, b[2, 0]), np.full(n * N, b[3, 0])])
    hi = np.concatenate([np.full(n, b[0, 1]), np.full(n, b[1, 1]), np.full(n, b[2, 1]), np.full(n * N, b[3, 1])])
    nb = 4 if with_base and task.region is not None else 0
    steps = task.layout.steps() if task.layout is not None else np.zeros((0, 2), int)
    dead = STEP_FREE_RAD + STEP_FREE_RAD_PER_M * np.linalg.norm(tg.position[steps[:, 1]] - tg.position[steps[:, 0]],
                                                                axis=1)
    if nb:
        lo, hi = np.concatenate([lo, task.region[0]]), np.concatenate([hi, task.region[1]])
    return Problem(nb=nb, base_rp=tuple(task.spec.base_pose.rpy[:2]), steps=steps, step_dead=dead,  # type: ignore[arg-type]

        n=n, N=N, base=task.base, p_target=tg.position, R_target=tg.rotation,
        has_ori=tg.has_orientation, tol_p=tg.tol.scale_p, tol_o=tg.tol_o, tol=tg.tol, lo=lo, hi=hi,
        width=spec.link_width, radius=spec.link_width / np.sqrt(2.0),
        delta=spec.safety_margin, scene=task.scene,
    )


def unpack(x: np.ndarray, n: int, N: int) -> tuple[np.ndarray, np.ndarray]:
    """Full design vector -> (dh (n, 3) columns a, alpha, d; theta (N, n)); base entries after them are left."""
    dh = np.stack([x[:n], x[n:2 * n], x[2 * n:3 * n]], axis=1)
    return dh, x[3 * n:3 * n + N * n].reshape(N, n)


def pack(dh: np.ndarray, theta: np.ndarray) -> np.ndarray:
    """Inverse of :func:`unpack`."""
    dh = np.asarray(dh, dtype=float)
    return np.concatenate([dh[:, 0], dh[:, 1], dh[:, 2], np.asarray(theta, dtype=float).ravel()])


def column_map(n: int, N: int) -> np.ndarray:
    """(N, 4n) index into the full design vector of each elementary motion per TSL."""
    i = np.arange(n)
    per_joint = np.stack([np.zeros(n, int), 2 * n + i, i, n + i], axis=1)  # theta, d, a, alpha
    cm = np.tile(per_joint.reshape(1, 4 * n), (N, 1))
    cm[:, 0::4] = 3 * n + np.arange(N)[:, None] * n + i[None, :]
    return cm


class Evaluator:
    """Residuals, clearances and their Jacobians at a design vector, cached per x."""

    def __init__(self, prob: Problem) -> None:
        self.prob = prob
        self.cmap = column_map(prob.n, prob.N)
        if prob.nb:  # the base's motions map to the last nb entries of x, for every TSL
            base_cols = np.broadcast_to(prob.nx - prob.nb + np.arange(prob.nb), (prob.N, prob.nb))
            self.cmap = np.concatenate([base_cols, self.cmap], axis=1)
        self.pairs = candidate_pairs(prob.n)
        self._x = None
        t = prob.tol  # residual terms of the tolerance model (see the module docstring)
        self._S, self._c, self._Rd, self._W = t.pos_weight, t.pos_offset, t.ori_target, t.ori_weight
        self._B = t.g_code.shape[1]  # the other bounds per TSL

    # -- state -----------------------------------------------------------------
    def _update(self, x: np.ndarray) -> None:
        if self._x is not None and np.array_equal(x, self._x):
            return
        check_abort()  # a work item nobody will take ends here (engine.parallel)
        p = self.prob
        self._x = x.copy()
        self.dh, self.theta = unpack(x, p.n, p.N)
        base = p.base_at(x)
        self.frames = forward_kinematics(self.dh, self.theta, base)
        self.screws = elementary_screws(self.dh, self.frames)
        if p.nb:  # the base's motions first (every body moves with them): x, y, z along the world axes, yaw
            axis, point, is_rot = self.screws
            bax = np.broadcast_to(np.eye(3)[[0, 1, 2, 2]], (p.N, 4, 3))
            bpt = np.broadcast_to(base[:3, 3], (p.N, 4, 3))
            self.screws = (np.concatenate([bax, axis], axis=1), np.concatenate([bpt, point], axis=1),
                           np.concatenate([[False, False, False, True], is_rot]))
        self._clear = None

    def _scatter(self, g_elem: np.ndarray) -> np.ndarray:
        """(N, K, 4n) per-TSL elementary gradients -> (N, K, nx) design-vector gradients."""
        N, K, _ = g_elem.shape
        out = np.zeros((N, K, self.prob.nx))
        out[np.arange(N)[:, None, None], np.arange(K)[None, :, None], self.cmap[:, None, :]] = g_elem
        return out

    # -- pose ------------------------------------------------------------------
    def residual(self, x: np.ndarray) -> np.ndarray:
        """Normalized pose residuals ((12 + B) N,): position (3), chordal orientation (9), then
        the B other bounds of the tolerance model (:meth:`Tolerances.general_residual`).

        The default orientation part is vec(R - R_d) / (sqrt(2) tol_o): smooth everywhere,
        zero exactly where the geodesic is, and of norm 2 sin(phi / 2) / tol_o ~ phi / tol_o.
        """
        self._update(x)
        p = self.prob
        T = self.frames[:, -1]
        e_p = np.einsum("nij,nj->ni", self._S, T[:, :3, 3] - p.p_target) - self._c
        e_o = (T[:, :3, :3] - self._Rd).reshape(p.N, 9) * self._W
        parts = [e_p, e_o] + ([p.tol.general_residual(T)[0]] if self._B else [])  # the other bounds after the 12
        res = np.concatenate(parts, axis=1).ravel()
        return np.concatenate([res, self._steps()[0]]) if len(p.steps) else res

    def _steps(self) -> tuple[np.ndarray, np.ndarray]:
        """The continuity rows (P n,) of the path samples (the module doc of STEP_FREE_RAD) and
        their Jacobian (P n, nx)."""
        p = self.prob
        a, b = p.steps[:, 0], p.steps[:, 1]
        d = self.theta[b] - self.theta[a]  # (P, n)
        if p.hi[-1 - p.nb] - p.lo[-1 - p.nb] >= 2 * np.pi - 1e-9:  # periodic joints: the shorter way round
            d = np.mod(d + np.pi, 2 * np.pi) - np.pi
        over = np.abs(d) - p.step_dead[:, None]
        r = np.maximum(over, 0.0) / STEP_SCALE_RAD
        g = np.sign(d) * (over > 0) / STEP_SCALE_RAD
        J = np.zeros((r.size, p.nx))
        rows = np.arange(r.size).reshape(r.shape)
        cols = 3 * p.n + np.arange(p.n)[None, :]
        J[rows, cols + b[:, None] * p.n] = g
        J[rows, cols + a[:, None] * p.n] = -g
        return r.ravel(), J

    def pose(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Normalized residuals ((12 + B) N,) and their Jacobian ((12 + B) N, nx)."""
        res = self.residual(x)
        p = self.prob
        axis, point, is_rot = self.screws
        v = point_velocities(axis, point, is_rot, self.frames[:, -1:, :3, 3])[:, 0]  # (N, 4n, 3)
        omega = axis * is_rot[None, :, None]
        Jp = np.einsum("nij,nmj->nim", self._S, v)  # (N, 3, 4n)
        R = self.frames[:, -1, :3, :3]
        # d R[:, c] / d q_m = omega_m x R[:, c]  ->  (N, 4n, 3 rows, 3 cols)
        dR = cross(omega[:, :, None, :], np.swapaxes(R, 1, 2)[:, None, :, :])
        Jo = np.swapaxes(dR, 2, 3).reshape(p.N, -1, 9).transpose(0, 2, 1) * self._W[:, :, None]
        blocks = [Jp, Jo]
        if self._B:  # de/dq_m = de/dp . v_m + de/dw . omega_m
            _, dp, dw = p.tol.general_residual(self.frames[:, -1])
            blocks.append(np.einsum("nbi,nmi->nbm", dp, v) + np.einsum("nbi,nmi->nbm", dw, omega))
        jac = self._scatter(np.concatenate(blocks, axis=1)).reshape(p.N * (12 + self._B), p.nx)
        if len(p.steps):
            jac = np.concatenate([jac, self._steps()[1]])
        return res, jac

    def tsl_errors(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(position error [m] (N,), orientation angle [rad] (N,): the geodesic or the tool
        axis tilt, 0 where not asked)."""
        self._update(x)
        return self.prob.tol.errors(self.frames[:, -1])

    def normalized_errors(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Normalized (position, orientation) errors (N,) each, <= 1 within tolerance."""
        self._update(x)
        return self.prob.tol.normalized(self.frames[:, -1])

    # -- clearance -------------------------------------------------------------
    def clearance(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Constraint values g (G,) [m] (>= 0 is feasible) and Jacobian (G, nx)."""
        self._update(x)
        if self._clear is None:
            g_o, J_o = self._obstacle_terms()
            g_s, J_s = self._self_terms()
            self._clear = (np.concatenate([g_o, g_s]), np.concatenate([J_o, J_s]))
        return self._clear

    def _witness_grad(self, pts, seg_idx, tpar, normal, own) -> np.ndarray:
        """d(normal . p)/d(motion) for witness points p on segments: (N, K, 4n)."""
        axis, point, is_rot = self.screws
        m = np.arange(axis.shape[1])
        own_k = own[seg_idx] + self.prob.nb  # the base's motions come first
        g = normal_velocities(axis, point, is_rot, pts, normal) * (m[None, :] < own_k[:, None])[None]
        own_axis = axis[:, own_k]  # (N, K, 3)
        g[:, np.arange(len(seg_idx)), own_k] += tpar * np.einsum("nkc,nkc->nk", own_axis, normal)
        return g

    def _obstacle_terms(self) -> tuple[np.ndarray, np.ndarray]:
        p = self.prob
        seg = segments(self.dh, self.frames)
        N, S = seg.start.shape[:2]
        M = p.scene.count
        if M == 0:
            return np.zeros(0), np.zeros((0, p.nx))
        a, b = seg.start.reshape(-1, 3), seg.end.reshape(-1, 3)
        db, tb, nb = segment_box_distances(a, b, p.scene)
        dm, tm, nm = segment_mesh_distances(a, b, p.radius, p.scene)
        dist = np.concatenate([db - p.radius, dm], axis=1).reshape(N, S * M)
        t = np.concatenate([tb, tm], axis=1).reshape(N, S * M)
        nrm = np.concatenate([nb, nm], axis=1).reshape(N, S * M, 3)
        seg_idx = np.repeat(np.arange(S), M)
        pts = (seg.start[:, seg_idx] + t[..., None] * (seg.end - seg.start)[:, seg_idx])
        g = self._witness_grad(pts, seg_idx, t, nrm, seg.own_motion)
        # degenerate segments have no box (as in the exact check): no constraint
        solid = seg.solid[seg_idx]
        val = np.where(solid[None], dist - p.delta, 1.0)
        return val.ravel(), (self._scatter(g) * solid[None, :, None]).reshape(N * S * M, p.nx)

    def _self_terms(self) -> tuple[np.ndarray, np.ndarray]:
        p = self.prob
        P = len(self.pairs)
        if P == 0:
            return np.zeros(0), np.zeros((0, p.nx))
        seg = segments(self.dh, self.frames)
        s1, s2 = self.pairs[:, 0], self.pairs[:, 1]
        st, en = seg.start, seg.end
        dist, s, t, nrm = segment_segment(st[:, s1], en[:, s1], st[:, s2], en[:, s2])
        pp = st[:, s1] + s[..., None] * (en - st)[:, s1]
        qq = st[:, s2] + t[..., None] * (en - st)[:, s2]
        g = (self._witness_grad(pp, s1, s, nrm, seg.own_motion)
             - self._witness_grad(qq, s2, t, nrm, seg.own_motion))
        active = active_pair_mask(seg.length, self.pairs)
        val = np.where(active[None], dist - 2 * p.radius - p.delta, 1.0)
        J = self._scatter(g * active[None, :, None])
        return val.ravel(), J.reshape(p.N * P, p.nx)
