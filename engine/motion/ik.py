"""Joint-limited numerical inverse kinematics of a serial revolute chain.

Full-pose targets go to TRAC-IK itself (``pytracik``, the compiled library: KDL's
Newton with random restarts racing an SQP, first answer wins) on a URDF written from the
chain (:func:`tracik_urdf`), with joints whose limits span a whole turn passed as
continuous and the answer wrapped back into the limits.  Position-only targets (and
explicit ``strategies``) use TRAC-IK's recipe in numpy/scipy: two solvers, restarts from
random seeds inside the joint limits, a wall-time budget, and the first answer within
tolerance wins.  ``bench/ik.py`` measures both against TRAC-IK's own Python wrapper.

* ``"dls"``: damped least squares (Levenberg-Marquardt damping adapted per step) on
  the Newton step, with every iterate clamped to the joint limits.
* ``"sqp"``: :func:`scipy.optimize.least_squares` (trust-region reflective) with the
  joint limits as bounds.
* ``"tracik"``: TRAC-IK (full-pose targets only), its answer checked by the chain's FK
  and, if outside the tolerance norms (TRAC-IK bounds each twist component), polished
  by a few Newton steps.

The chain is ``T_tool = base . prod_i (F_i . Rot(axis_i, q_i)) . F_tool``; it is built
from a DH table (:meth:`Chain.from_dh`, same convention as :mod:`engine.synthesis.kinematics`)
or from the revolute joints of a URDF (:meth:`Chain.from_urdf`).  Lengths in m,
angles in rad.
"""
from __future__ import annotations

import io
import math
import time
from dataclasses import dataclass
from typing import Optional, Sequence

import numpy as np
from scipy.optimize import least_squares

from engine.synthesis.kinematics import cross, dh_transform, is_full_turn, log_so3, rpy_from_matrix

STRATEGIES = ("dls", "sqp")  # the own solvers
TRACIK = "tracik"


@dataclass(frozen=True)
class Chain:
    """A serial chain of revolute joints.

    fixed : (n + 1, 4, 4) fixed transforms; ``fixed[i]`` precedes joint i and
        ``fixed[n]`` is the tool offset after the last joint.
    axes : (n, 3) unit joint axes in the joint frames.
    lower, upper : (n,) joint limits [rad].
    base : (4, 4) base pose.
    joint_names : n names.
    """

    fixed: np.ndarray
    axes: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    base: np.ndarray
    joint_names: tuple

    def __post_init__(self) -> None:
        # constants of the inner loop: Rodrigues' K and K^2 per axis, axes before the joint
        ax = np.asarray(self.axes, dtype=float)
        K = np.zeros((len(ax), 3, 3))
        K[:, 0, 1], K[:, 0, 2], K[:, 1, 2] = -ax[:, 2], ax[:, 1], -ax[:, 0]
        K[:, 1, 0], K[:, 2, 0], K[:, 2, 1] = ax[:, 2], -ax[:, 1], ax[:, 0]
        object.__setattr__(self, "_K", K)
        object.__setattr__(self, "_K2", K @ K)
        object.__setattr__(self, "_eye4", np.eye(4))
        object.__setattr__(self, "_axes_prev", np.einsum("nij,nj->ni", self.fixed[:-1, :3, :3], ax))
        object.__setattr__(self, "_tracik", {})  # TRAC-IK solvers by (timeout, epsilon)

    @property
    def n(self) -> int:
        return len(self.axes)

    @classmethod
    def from_dh(cls, dh: np.ndarray, limits: Optional[np.ndarray] = None,
                base: Optional[np.ndarray] = None) -> "Chain":
        """Chain of a DH table ``dh`` (n, 3) with columns (a [m], alpha [rad], d [m]).

        limits : (n, 2) [rad], default [-pi, pi] for every joint.  base : (4, 4).
        """
        dh = np.asarray(dh, dtype=float)
        if dh.ndim != 2 or dh.shape[1] != 3:
            raise ValueError(f"dh must have shape (n, 3), got {dh.shape}")
        n = len(dh)
        lim = _limits(limits, n)
        fixed = np.empty((n + 1, 4, 4))
        fixed[0] = np.eye(4)
        fixed[1:] = dh_transform(dh[:, 0], dh[:, 1], dh[:, 2], np.zeros(n))
        axes = np.tile([0.0, 0.0, 1.0], (n, 1))
        names = tuple(f"joint_{i + 1}" for i in range(n))
        return cls(fixed, axes, lim[:, 0], lim[:, 1], _base(base), names)

    @classmethod
    def from_urdf(cls, urdf: str, base_link: str, tip_link: str) -> "Chain":
        """Chain from ``base_link`` to ``tip_link`` of a URDF (file path or XML text).

        Fixed joints fold into the fixed transforms; revolute and continuous joints
        become chain joints (continuous ones get limits [-pi, pi]).  Prismatic and other
        joint types raise ValueError.
        """
        import yourdfpy

        src = io.StringIO(urdf) if urdf.lstrip().startswith("<") else urdf
        robot = yourdfpy.URDF.load(src, build_scene_graph=False, load_meshes=False)
        by_child = {j.child: j for j in robot.robot.joints}
        joints = []
        link = tip_link
        while link != base_link:
            if link not in by_child:
                raise ValueError(f"no joint chain from {base_link!r} to {tip_link!r} (stuck at {link!r})")
            joints.append(by_child[link])
            link = by_child[link].parent
        return cls._from_joints(joints[::-1])

    @classmethod
    def _from_joints(cls, joints: Sequence) -> "Chain":
        fixed, axes, lo, hi, names = [], [], [], [], []
        acc = np.eye(4)
        for j in joints:
            origin = np.eye(4) if j.origin is None else np.asarray(j.origin, dtype=float)
            acc = acc @ origin
            if j.type == "fixed":
                continue
            if j.type not in ("revolute", "continuous"):
                raise ValueError(f"joint {j.name!r}: type {j.type!r} is not supported (revolute only)")
            axis = np.asarray(j.axis if j.axis is not None else [1.0, 0.0, 0.0], dtype=float)
            fixed.append(acc)
            axes.append(axis / np.linalg.norm(axis))
            has_lim = j.type == "revolute" and j.limit is not None and j.limit.lower is not None
            lo.append(float(j.limit.lower) if has_lim else -np.pi)
            hi.append(float(j.limit.upper) if has_lim else np.pi)
            names.append(j.name)
            acc = np.eye(4)
        fixed.append(acc)
        return cls(np.array(fixed), np.array(axes).reshape(-1, 3), np.array(lo), np.array(hi),
                   np.eye(4), tuple(names))

    def fk(self, q: np.ndarray) -> np.ndarray:
        """Tool pose (4, 4) at joint values q (n,) [rad]."""
        return self.fk_jacobian(np.asarray(q, dtype=float)[None])[0][0]

    def fk_jacobian(self, Q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Tool poses (B, 4, 4) and world-frame geometric Jacobians (B, 6, n) at Q (B, n).

        Rows of J are (v [m/rad], w).  Vectorized over the batch: the IK runs many
        restarts at once.
        """
        Q = np.asarray(Q, dtype=float)
        B, n = Q.shape
        R = np.broadcast_to(self._eye4, (B, n, 4, 4)).copy()
        R[:, :, :3, :3] += np.sin(Q)[..., None, None] * self._K + (1.0 - np.cos(Q))[..., None, None] * self._K2
        M = self.fixed[:-1] @ R  # (B, n, 4, 4)
        prev = np.empty((B, n, 4, 4))
        T = np.broadcast_to(self.base, (B, 4, 4))
        for i in range(n):
            prev[:, i] = T
            T = T @ M[:, i]
        T = T @ self.fixed[-1]
        # joint i's axis and origin: frame prev[i] . fixed[i] (its rotation keeps the axis)
        z = (prev[..., :3, :3] @ self._axes_prev[..., None])[..., 0]  # (B, n, 3)
        o = (prev[..., :3, :] @ self.fixed[:-1, :, 3, None])[..., 0]
        r = T[:, None, :3, 3] - o
        J = np.empty((B, 6, n))
        J[:, :3] = np.swapaxes(cross(z, r), 1, 2)
        J[:, 3:] = np.swapaxes(z, 1, 2)
        return T, J


def _limits(limits: Optional[np.ndarray], n: int) -> np.ndarray:
    if limits is None:
        return np.tile([-np.pi, np.pi], (n, 1))
    lim = np.asarray(limits, dtype=float)
    if lim.shape != (n, 2) or np.any(lim[:, 0] > lim[:, 1]):
        raise ValueError(f"limits must have shape ({n}, 2) with lo <= hi, got {lim.shape}")
    return lim


def _base(base: Optional[np.ndarray]) -> np.ndarray:
    if base is None:
        return np.eye(4)
    b = np.asarray(base, dtype=float)
    if b.shape != (4, 4):
        raise ValueError(f"base must have shape (4, 4), got {b.shape}")
    return b


@dataclass
class IKResult:
    """Outcome of :func:`solve_ik` (scipy-style: failure is a status, not an exception).

    success : a solution within tolerance was found.
    status : 0 converged, 1 time budget exhausted, 2 attempt limit reached.
    q : (n,) [rad] the solution, or the best iterate when ``success`` is False.
    position_error [m], orientation_error [rad] of ``q`` (orientation 0 if position-only).
    strategy : the solver that produced ``q``; attempts : solver runs; seconds : wall time.
    """

    success: bool
    status: int
    message: str
    q: np.ndarray
    position_error: float
    orientation_error: float
    strategy: str
    attempts: int
    seconds: float


class _Problem:
    """Residuals and Jacobians of one IK target (position-only when R is None), batched."""

    near = 1e-3  # [m]: a DLS member farther than this after max_age iterations restarts

    def __init__(self, chain: Chain, p: np.ndarray, R: Optional[np.ndarray], rot_weight: float):
        self.chain, self.p, self.R, self.w = chain, p, R, rot_weight

    def errors(self, Q: np.ndarray):
        """At Q (B, n): residuals E (B, m), Jacobians (B, m, n) of -E, errors ep, eo (B,).

        m = 3 (position) or 6 (position, rot_weight * rotation vector).
        """
        T, J = self.chain.fk_jacobian(Q)
        ep = self.p - T[:, :3, 3]
        if self.R is None:
            return ep, J[:, :3], np.linalg.norm(ep, axis=1), np.zeros(len(Q))
        eo = log_so3(self.R @ np.swapaxes(T[:, :3, :3], 1, 2))
        E = np.concatenate([ep, self.w * eo], axis=1)
        Jw = np.concatenate([J[:, :3], self.w * J[:, 3:]], axis=1)
        return E, Jw, np.linalg.norm(ep, axis=1), np.linalg.norm(eo, axis=1)

    def pose_errors(self, q: np.ndarray) -> tuple[float, float]:
        """Position [m] and orientation [rad] errors at one q (n,)."""
        _, _, ep, eo = self.errors(np.asarray(q, dtype=float)[None])
        return float(ep[0]), float(eo[0])


def _dls(prob: _Problem, Q0: np.ndarray, ok, deadline: float, rng: np.random.Generator,
         max_iter: int = 80, max_age: int = 12, near: Optional[float] = None) -> np.ndarray:
    """Damped least squares with joint clamping on a batch of seeds Q0 (B, n).

    Each member adapts its own Levenberg-Marquardt damping; a member that stalls (damping
    above 1e5) or is still farther than ``near`` (position + weighted rotation error)
    after ``max_age`` iterations restarts from a random seed.  Returns the first member within tolerance, else the member of least error.
    """
    lo, hi = prob.chain.lower, prob.chain.upper
    near = prob.near if near is None else near
    Q = np.clip(Q0, lo, hi)
    E, J, ep, eo = prob.errors(Q)
    cost = np.einsum("bm,bm->b", E, E)
    lam = np.full(len(Q), 1e-2)
    age = np.zeros(len(Q), dtype=int)
    eye = np.eye(E.shape[1])
    best_q, best = Q[0].copy(), np.inf
    for _ in range(max_iter):
        done = ok(ep, eo)
        if done.any():
            return Q[np.argmax(done)]
        score = ep + prob.w * eo
        if score.min() < best:
            best, best_q = float(score.min()), Q[np.argmin(score)].copy()
        if time.perf_counter() > deadline:
            break
        stale = (lam > 1e5) | ((age >= max_age) & (score > near))
        if stale.any():
            Q[stale] = rng.uniform(lo, hi, (int(stale.sum()), len(lo)))
            lam[stale], age[stale] = 1e-2, 0
            E, J, ep, eo = prob.errors(Q)
            cost = np.einsum("bm,bm->b", E, E)
        A = J @ np.swapaxes(J, 1, 2) + lam[:, None, None] * eye
        step = (np.swapaxes(J, 1, 2) @ np.linalg.solve(A, E[..., None]))[..., 0]
        Qn = np.clip(Q + step, lo, hi)
        En, Jn, epn, eon = prob.errors(Qn)
        cn = np.einsum("bm,bm->b", En, En)
        better = cn < cost
        Q[better], E[better], J[better] = Qn[better], En[better], Jn[better]
        ep[better], eo[better], cost[better] = epn[better], eon[better], cn[better]
        lam = np.where(better, np.maximum(lam * 0.3, 1e-9), lam * 10.0)
        age += 1
    return best_q


def _sqp(prob: _Problem, Q0: np.ndarray, ok, deadline: float, rng: np.random.Generator) -> np.ndarray:
    """Bounded trust-region least squares (scipy) from the first seed of Q0 (B, n)."""
    lo, hi = prob.chain.lower, prob.chain.upper
    eps = 1e-9
    x0 = np.clip(Q0[0], lo + eps * (hi - lo), hi - eps * (hi - lo))
    fixed = hi - lo <= 0
    if np.any(fixed):  # scipy needs lo < hi: widen a locked joint by a hair
        lo, hi = lo - fixed * 1e-12, hi + fixed * 1e-12

    def fun(q):
        return prob.errors(q[None])[0][0]

    def jac(q):
        return -prob.errors(q[None])[1][0]

    res = least_squares(fun, x0, jac=jac, bounds=(lo, hi), method="trf",
                        xtol=1e-12, ftol=1e-12, gtol=1e-12, max_nfev=60)
    return np.clip(res.x, prob.chain.lower, prob.chain.upper)


def tracik_urdf(chain: Chain) -> str:
    """URDF text of ``chain`` from link ``base`` to link ``tip`` (TRAC-IK's input).

    Joint i sits at ``fixed[i]`` with its axis; joints whose limits span a whole turn
    are ``continuous`` (TRAC-IK then leaves them unbounded: no limit to get stuck at),
    the others ``revolute`` with their limits; ``fixed[n]`` is a fixed joint to ``tip``.
    The chain's base pose is not in the file (targets are moved into the base frame).
    """
    def origin(T):
        xyz = " ".join(repr(float(v)) for v in T[:3, 3])
        rpy = " ".join(repr(float(v)) for v in rpy_from_matrix(T[:3, :3]))
        return f'<origin xyz="{xyz}" rpy="{rpy}"/>'

    links = ["base"] + [f"l{i + 1}" for i in range(chain.n)] + ["tip"]
    out = ['<?xml version="1.0"?>', '<robot name="chain">'] + [f'<link name="{n}"/>' for n in links]
    for i in range(chain.n):
        axis = " ".join(repr(float(v)) for v in chain.axes[i])
        full = bool(is_full_turn(chain.lower[i], chain.upper[i]))
        lo, hi = float(chain.lower[i]), float(chain.upper[i])
        lim = "" if full else f'<limit lower="{lo!r}" upper="{hi!r}" effort="1" velocity="1"/>'
        out.append(f'<joint name="j{i + 1}" type="{"continuous" if full else "revolute"}">'
                   f'<parent link="{links[i]}"/><child link="{links[i + 1]}"/>{origin(chain.fixed[i])}'
                   f'<axis xyz="{axis}"/>{lim}</joint>')
    out.append(f'<joint name="tool" type="fixed"><parent link="{links[-2]}"/><child link="tip"/>'
               f'{origin(chain.fixed[-1])}</joint>')
    return "\n".join(out + ["</robot>"])


def tracik_available() -> bool:
    """Whether TRAC-IK (the ``pytracik`` wheel) can be imported on this platform."""
    try:
        import pytracik  # noqa: F401
    except ImportError:
        return False
    return True


def _tracik_solver(chain: Chain, timeout: float, epsilon: float):
    """The chain's TRAC-IK solver for one timeout [s] and epsilon, built once (Speed mode)."""
    import pytracik

    key = (round(timeout, 4), epsilon)
    cache = chain._tracik
    if key not in cache:
        if len(cache) >= 8:
            cache.pop(next(iter(cache)))
        cache[key] = pytracik.TRAC_IK("base", "tip", tracik_urdf(chain), max(key[0], 1e-4), epsilon,
                                      pytracik.SolveType.Speed)
    return cache[key]


def _quaternion(R: np.ndarray) -> tuple[float, float, float, float]:
    """(x, y, z, w) of a rotation matrix R (3, 3), Shepperd's method."""
    (m00, m01, m02), (m10, m11, m12), (m20, m21, m22) = R.tolist()
    tr = m00 + m11 + m22
    if tr > 0:
        s = 2.0 * math.sqrt(tr + 1.0)
        return (m21 - m12) / s, (m02 - m20) / s, (m10 - m01) / s, 0.25 * s
    if m00 > m11 and m00 > m22:
        s = 2.0 * math.sqrt(1.0 + m00 - m11 - m22)
        return 0.25 * s, (m01 + m10) / s, (m02 + m20) / s, (m21 - m12) / s
    if m11 > m22:
        s = 2.0 * math.sqrt(1.0 + m11 - m00 - m22)
        return (m01 + m10) / s, 0.25 * s, (m12 + m21) / s, (m02 - m20) / s
    s = 2.0 * math.sqrt(1.0 + m22 - m00 - m11)
    return (m02 + m20) / s, (m12 + m21) / s, 0.25 * s, (m10 - m01) / s


def _wrap_into(q: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """q (n,) with every joint whose range spans a whole turn moved by whole turns into it."""
    return np.where(is_full_turn(lo, hi), lo + np.mod(q - lo, 2.0 * np.pi), q)


def _tracik_run(prob: _Problem, q_seed: np.ndarray, ok, deadline: float, tolerances: tuple[float, float]):
    """One TRAC-IK call with the time left before ``deadline``: (q (n,), position error [m],
    orientation error [rad]) within tolerance, or None.

    TRAC-IK's epsilon bounds each twist component: min(tolerances) / sqrt(3), so that
    its answers meet the tolerances as norms; each answer is checked with TRAC-IK's FK
    (the same chain) against the norms and, if outside, polished by Newton steps
    (:func:`_polish`)."""
    import pytracik

    chain = prob.chain
    left = deadline - time.perf_counter()
    if left <= 0:
        return None
    solver = _tracik_solver(chain, left, min(tolerances) / math.sqrt(3.0))
    Rb, ob = chain.base[:3, :3], chain.base[:3, 3]
    p = Rb.T @ (prob.p - ob)
    x, y, z, w = _quaternion(Rb.T @ prob.R)
    seed = np.clip(q_seed, chain.lower, chain.upper)
    r = pytracik.ik(solver, seed, float(p[0]), float(p[1]), float(p[2]), x, y, z, w)
    if r[0] < 0:
        return None
    q = _wrap_into(np.asarray(r[1:], dtype=float), chain.lower, chain.upper)
    T = pytracik.fk(solver, q)
    ep = float(np.linalg.norm(T[:3, 3] - p))
    cos = 0.5 * (float(np.einsum("ij,ij->", T[:3, :3], Rb.T @ prob.R)) - 1.0)
    eo = math.acos(min(1.0, max(-1.0, cos)))
    if ok(ep, eo):
        return q, ep, eo
    q = _polish(prob, q, ok)
    ep, eo = prob.pose_errors(q)
    return (q, ep, eo) if ok(ep, eo) else None


def _polish(prob: _Problem, q: np.ndarray, ok, steps: int = 4) -> np.ndarray:
    """Up to ``steps`` Newton (least-squares) steps from q (n,), clamped to the limits."""
    lo, hi = prob.chain.lower, prob.chain.upper
    for _ in range(steps):
        E, J, ep, eo = prob.errors(q[None])
        if ok(ep, eo)[0]:
            break
        q = np.clip(q + np.linalg.lstsq(J[0], E[0], rcond=None)[0], lo, hi)
    return q


BOX_INSIDE = 0.5  # the own IK aims at the inner half of each position interval


class _TolProblem(_Problem):
    """An IK target given by a tolerance model (:class:`engine.tolerance.Tolerances`, one
    TSL): position intervals or a free roll, which TRAC-IK's targets cannot express
    (``pytracik.ik`` takes a full pose and one epsilon).  Residuals and the errors ep, eo
    are normalized (1 on the tolerance's edge): the box's centre, the rotation vector that
    turns the tool axis onto its direction (its roll component is zero by construction)."""

    near = 1.0  # normalized: restart members still outside the tolerance

    def __init__(self, chain: Chain, tol) -> None:
        super().__init__(chain, tol.position[0], tol.rotation[0], 1.0)
        self.tol = tol

    def errors(self, Q: np.ndarray):
        T, J = self.chain.fk_jacobian(Q)
        tol = self.tol.tile(len(Q))
        e, S = tol.position_residual(T[:, :3, 3], BOX_INSIDE)
        Ep, Jp = -e, S @ J[:, :3]
        z = T[:, :3, 2]
        c = cross(z, tol.axis)
        s = np.linalg.norm(c, axis=1)
        tilt = np.arctan2(s, np.einsum("bi,bi->b", z, tol.axis))
        r_axis = c * (tilt / np.where(s < 1e-12, 1.0, s))[:, None]
        Jw_axis = (np.eye(3) - z[:, :, None] * z[:, None, :]) @ J[:, 3:]
        r_geo = log_so3(tol.rotation @ np.swapaxes(T[:, :3, :3], 1, 2))
        kind = tol.o_kind[:, None]
        Eo = np.where(kind == 2, r_axis, np.where(kind == 1, r_geo, 0.0)) / tol.angle[:, None]
        Jo = np.where(kind[:, :, None] == 2, Jw_axis, np.where(kind[:, :, None] == 1, J[:, 3:], 0.0)) \
            / tol.angle[:, None, None]
        ep, eo = tol.normalized(T)
        return np.concatenate([Ep, Eo], axis=1), np.concatenate([Jp, Jo], axis=1), ep, eo


_SOLVERS = {"dls": _dls, "sqp": _sqp}


def solve_ik(chain: Chain, position: np.ndarray, rotation: Optional[np.ndarray] = None,
             seed_q: Optional[np.ndarray] = None, position_tolerance: float = 1e-5,
             orientation_tolerance: float = 1e-4, time_budget_s: float = 0.05,
             max_attempts: int = 1000, rng: Optional[np.random.Generator] = None,
             strategies: Optional[Sequence[str]] = None, rot_weight: float = 0.5,
             batch: int = 16, tolerance=None, aim: float = 0.01) -> IKResult:
    """Joint values that put the tool at ``position`` (and ``rotation``).

    strategies : None picks the faster path by target: TRAC-IK (``"tracik"``) for a
    full pose when pytracik is installed, else the own solvers :data:`STRATEGIES`.
    A "tracik" run gets the whole remaining budget (TRAC-IK restarts inside it); it is
    the fastest by ``bench/ik.py`` but not repeatable run to run (its two solvers race
    in threads and restart from its own random seeds).

    position : (3,) [m] world tool position.  rotation : (3, 3) or None (position-only).
    seed_q : (n,) [rad] first seed (default mid-limits); restarts are uniform in the
    limits from ``rng`` (default ``np.random.default_rng(0)``).  The strategies take
    turns, one run each, until one result is within ``position_tolerance`` [m] and
    ``orientation_tolerance`` [rad] or the ``time_budget_s`` [s] runs out: a "dls" run
    iterates ``batch`` seeds at once (the first run: ``seed_q`` and random ones), an
    "sqp" run polishes the best answer of the "dls" runs (alone: ``seed_q``, then random
    seeds).
    rot_weight [m/rad] scales the orientation residual against the position residual.

    tolerance : one TSL's :class:`engine.tolerance.Tolerances` (N = 1); it replaces
    ``position``, ``rotation`` and the two tolerances.  The default sphere and geodesic
    aim at ``aim`` times them, by the path above.  Other kinds (position intervals, a
    free roll) go to the own solvers (TRAC-IK cannot express them): success is both
    normalized errors <= ``aim`` (a box's: <= min(1, BOX_INSIDE + ``aim``)), and the errors
    reported are normalized ones.
    """
    t0 = time.perf_counter()
    if strategies is None:
        strategies = (TRACIK,) if rotation is not None and tracik_available() else STRATEGIES
    own = tolerance is not None and not bool(tolerance.default[0])
    if own:
        strategies = STRATEGIES if TRACIK in strategies else strategies
        position, rotation = tolerance.position[0], None
        orientation_tolerance = aim
        position_tolerance = min(1.0, BOX_INSIDE + aim) if tolerance.p_kind[0] else aim
    elif tolerance is not None:  # the default kinds: aim at a fraction of the sphere and geodesic
        position = tolerance.position[0]
        rotation = tolerance.rotation[0] if tolerance.o_kind[0] else None
        position_tolerance, orientation_tolerance = aim * tolerance.radius[0], aim * tolerance.angle[0]
        if rotation is None and TRACIK in strategies:
            strategies = STRATEGIES
    p, R, q_seed = _check_inputs(chain, position, rotation, seed_q, strategies)
    rng = np.random.default_rng(0) if rng is None else rng
    prob = _TolProblem(chain, tolerance) if own else _Problem(chain, p, R, rot_weight)
    deadline = t0 + time_budget_s

    def ok(ep, eo):
        return (ep <= position_tolerance) & (eo <= orientation_tolerance)

    best = (np.inf, q_seed, strategies[0])
    attempt = 0
    while attempt < max_attempts and (attempt == 0 or time.perf_counter() < deadline):
        name = strategies[attempt % len(strategies)]
        q0 = _seeds(chain, name, attempt, strategies, q_seed, best[1], batch, rng)
        attempt += 1
        hit = _tracik_run(prob, q0[0], ok, deadline, (position_tolerance, orientation_tolerance)) \
            if name == TRACIK else None
        if hit is not None:  # TRAC-IK's answer, its errors by TRAC-IK's FK of the same chain
            q, ep, eo = hit
        else:
            q = q0[0] if name == TRACIK else _SOLVERS[name](prob, q0, ok, deadline, rng)
            ep, eo = prob.pose_errors(q)
        if ok(ep, eo):
            return IKResult(True, 0, f"converged ({name}, attempt {attempt})", q, ep, eo, name,
                            attempt, time.perf_counter() - t0)
        if ep + rot_weight * eo < best[0]:
            best = (ep + rot_weight * eo, q, name)
    _, q, name = best
    ep, eo = prob.pose_errors(q)
    status = 2 if attempt >= max_attempts else 1
    why = "attempt limit reached" if status == 2 else f"time budget {time_budget_s:g} s exhausted"
    return IKResult(False, status, f"{why} after {attempt} attempts; best position error {ep:.3g} m, "
                    f"orientation error {eo:.3g} rad", q, ep, eo, name, attempt, time.perf_counter() - t0)


def _check_inputs(chain: Chain, position, rotation, seed_q, strategies):
    """(p (3,), R (3, 3) or None, q_seed (n,)), or ValueError naming the argument."""
    p = np.asarray(position, dtype=float)
    if p.shape != (3,):
        raise ValueError(f"position must have shape (3,), got {p.shape}")
    R = None if rotation is None else np.asarray(rotation, dtype=float)
    if R is not None and R.shape != (3, 3):
        raise ValueError(f"rotation must have shape (3, 3), got {R.shape}")
    bad = [s for s in strategies if s not in STRATEGIES + (TRACIK,)]
    if bad or not strategies:
        raise ValueError(f"strategies must be a non-empty subset of {STRATEGIES + (TRACIK,)}, "
                         f"got {list(strategies)}")
    if TRACIK in strategies and R is None:
        raise ValueError("strategies: 'tracik' needs a full-pose target (rotation is None)")
    q_seed = 0.5 * (chain.lower + chain.upper) if seed_q is None else np.asarray(seed_q, dtype=float)
    if q_seed.shape != (chain.n,):
        raise ValueError(f"seed_q must have shape ({chain.n},), got {q_seed.shape}")
    return p, R, q_seed


def _seeds(chain: Chain, name: str, attempt: int, strategies, q_seed, q_best, batch: int, rng) -> np.ndarray:
    """Start points (B, n) of one solver run (see :func:`solve_ik`)."""
    if name == TRACIK:
        return (q_seed if attempt == 0 else rng.uniform(chain.lower, chain.upper))[None]
    if name == "sqp":
        after_dls = attempt > 0 and strategies[(attempt - 1) % len(strategies)] == "dls"
        q0 = q_best if after_dls else q_seed if attempt == 0 else rng.uniform(chain.lower, chain.upper)
        return np.asarray(q0, dtype=float)[None]
    q0 = rng.uniform(chain.lower, chain.upper, (max(1, batch), chain.n))
    if attempt < len(strategies):
        q0[0] = q_seed
    return q0
