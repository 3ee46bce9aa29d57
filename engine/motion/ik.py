"""Joint-limited numerical inverse kinematics of a serial revolute chain.

Full-pose targets go to TRAC-IK itself (``pytracik``, the compiled library: KDL's
Newton with random restarts racing an SQP, first answer wins) on a URDF written from the
chain (:func:`engine.motion.tracik.tracik_urdf`), with joints whose limits span a whole turn passed as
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

The chain is :class:`engine.motion.chain.Chain`.  Lengths in m, angles in rad.
"""
from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Optional, Sequence

import numpy as np
from scipy.optimize import least_squares

from modsynth.engine.motion.chain import Chain
from modsynth.engine.motion.tracik import tracik_available, tracik_run
from modsynth.engine.synthesis.kinematics import cross, log_so3
from modsynth.engine.tolerance import GENERAL_INSIDE

STRATEGIES = ("dls", "sqp")  # the own solvers
TRACIK = "tracik"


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
        if tol.g_code.shape[1]:  # the other bounds (CoBRA projections): rows of -e, de/dq
            e_g, dp, dw = tol.general_residual(T)
            Ep, Jp = np.concatenate([Ep, -e_g], axis=1), np.concatenate([Jp, dp @ J[:, :3] + dw @ J[:, 3:]], axis=1)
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
        if tolerance.general[0]:  # the other bounds' residuals vanish in the inner part (GENERAL_INSIDE)
            position_tolerance = orientation_tolerance = min(1.0, GENERAL_INSIDE + aim)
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
        hit = tracik_run(prob, q0[0], ok, deadline, (position_tolerance, orientation_tolerance)) \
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
