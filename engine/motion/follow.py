"""Following a process path: Cartesian tracking from pose to pose, its timing and its torques.

A path is executed, not planned.  :func:`follow` tracks the path's poses in order from the
joint values at its first pose: each pose by damped least squares from the state before
(:func:`track`: a local solve, never a restart, so the joint values change continuously and
stay on the IK branch they started on), within the joint limits (a joint that would have to
pass its limit ends the follow: no wrap).  Where a step would move some joint more than
``max_step`` (1 deg), interpolated poses (position linear, rotation slerp, the pose's
tolerance) are tracked in between, so consecutive states are at most ``max_step`` apart and
the tool stays within the tolerance between them: the midpoint of every step is checked too.
Every state is checked against the arm's whole geometry (the validator).

:func:`time_follow` times the followed states along the tool's arc length: at the path's
``speed`` where the joints' velocity and acceleration limits allow it (else slower there), as
fast as they allow without a speed, or at the task's ``times`` (checked against the limits),
rest to rest.  :func:`torque_ratios` gives |tau| / nominal at every timed state with gravity,
the inertial terms and the process wrench: tau = RNEA(q, qd, qdd) - J^T w (pinocchio's sign:
w acts on the arm).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Optional

import numpy as np
from scipy.spatial.transform import Rotation

from modsynth.engine.motion.chain import Chain
from modsynth.engine.motion.ik import _TolProblem
from modsynth.engine.tolerance import Tolerances

MAX_STEP_RAD = math.radians(1.0)  # the largest joint change between two followed states
ACCEPT = 1.0  # a tracked pose is accepted when its normalized error is within this (its tolerance)
TRACK_ITERATIONS = 40
MIN_DT = 1e-3  # [s] the least time between two followed states
MAX_SUBSTEPS = 64  # interpolated poses per pose-to-pose step at most


@dataclass
class Followed:
    """The outcome of :func:`follow` (a status, never an exception).

    ok : every pose was met in order, continuously and clear.  reason : why not (or a summary).
    q : (K, n) [rad] the followed states; pose : (K,) float, the path parameter of each state
    (pose index, fractional between poses); error : (K,) normalized tolerance error of each
    state (<= 1 within tolerance); worst_midpoint : the largest normalized error at a step's midpoint.
    """

    ok: bool
    reason: str
    q: np.ndarray
    pose: np.ndarray
    error: np.ndarray
    worst_midpoint: float = 0.0
    max_step_rad: float = 0.0


def path_targets(tol: Tolerances, s) -> Tolerances:
    """The tolerance model (K rows) at path parameters s (K,) of a path whose model is ``tol``
    (M poses): pose floor(s)'s tolerance, its nominal moved the fraction of the way to the next
    pose's (position linear, rotation slerp) -- what the follow tracks between two poses."""
    s = np.atleast_1d(np.asarray(s, dtype=float))
    M = len(tol.position)
    i = np.clip(np.floor(s + 1e-9).astype(int), 0, M - 1)
    j = np.minimum(i + 1, M - 1)
    u = np.clip(s - i, 0.0, 1.0)
    ri, rj = Rotation.from_matrix(tol.rotation[i]), Rotation.from_matrix(tol.rotation[j])
    R = (ri * Rotation.from_rotvec((ri.inv() * rj).as_rotvec() * u[:, None])).as_matrix()
    pos = (1 - u)[:, None] * tol.position[i] + u[:, None] * tol.position[j]
    return replace(Tolerances(**{f: getattr(tol, f)[i] for f in tol.__dataclass_fields__}), position=pos, rotation=R)


def _error(chain: Chain, tol: Tolerances, q: np.ndarray) -> float:
    return float(np.max(np.maximum(*tol.normalized(chain.fk(q)[None]))))


def track(chain: Chain, tol: Tolerances, q0: np.ndarray, iterations: int = TRACK_ITERATIONS) -> Optional[np.ndarray]:
    """Joint values near q0 (n,) [rad] that meet the one-pose tolerance ``tol``: damped least
    squares from q0 toward the pose's centre (the nominal; for an arm that cannot reach it
    exactly, e.g. fewer than 6 joints on a full pose, the nearest best fit), within the joint
    limits, run to convergence so that the states move with the path and never stand still
    inside the tolerance; None when the result is outside the tolerance (normalized error > 1)."""
    prob = _TolProblem(chain, tol)
    q = np.clip(np.asarray(q0, dtype=float), chain.lower, chain.upper)
    E, J, ep, eo = prob.errors(q[None])
    cost, lam = float(E[0] @ E[0]), 1e-6
    for _ in range(iterations):
        if cost < 1e-16:
            break
        A = J[0] @ J[0].T + lam * np.eye(J.shape[1])
        step = J[0].T @ np.linalg.solve(A, E[0])
        qn = np.clip(q + step, chain.lower, chain.upper)
        En, Jn, epn, eon = prob.errors(qn[None])
        cn = float(En[0] @ En[0])
        if cn < cost:
            done = cost - cn < 1e-10 * cost or np.abs(qn - q).max() < 1e-12
            q, E, J, ep, eo, cost, lam = qn, En, Jn, epn, eon, cn, max(lam * 0.3, 1e-12)
            if done:
                break
        else:
            lam *= 10.0
            if lam > 1e6:
                break
    return q if max(ep[0], eo[0]) <= ACCEPT else None


def follow(chain: Chain, validator, tol: Tolerances, q0: np.ndarray, first: int, last: int,
           max_step: float = MAX_STEP_RAD) -> Followed:
    """Follow poses ``first``..``last`` of the path whose tolerance model is ``tol`` (M poses)
    from q0 (n,) [rad], which meets pose ``first`` (module doc)."""
    q = np.asarray(q0, dtype=float)
    states, where, errs = [q], [float(first)], [_error(chain, tol.at(first), q)]
    worst_mid = 0.0

    def fail(why: str) -> Followed:
        return Followed(False, why, np.array(states), np.array(where), np.array(errs), worst_mid,
                        _max_step(states))

    if errs[0] > 1.0:
        return fail(f"pose {first}: the start state misses it (normalized error {errs[0]:.3f})")
    for i in range(first + 1, last + 1):
        q, subs = states[-1], 1
        while True:  # track pose i in ``subs`` equal parts from pose i - 1
            qs, ok = [], True
            for s in range(1, subs + 1):
                target = path_targets(tol, i - 1 + s / subs) if s < subs else tol.at(i)
                nxt = track(chain, target, qs[-1] if qs else q)
                if nxt is None:
                    ok = False
                    break
                qs.append(nxt)
            steps = np.abs(np.diff(np.array([q] + qs), axis=0)).max(axis=1) if ok else None
            if ok and steps.max() <= max_step:
                break
            if not ok and subs >= MAX_SUBSTEPS:
                return fail(f"pose {i}: no joint values near the state at pose {i - 1} meet it "
                            "(a singularity, a joint limit or the arm's reach)")
            if ok and subs >= MAX_SUBSTEPS:
                return fail(f"pose {i}: a joint moves {steps.max():.3f} rad between two of {subs} interpolated "
                            f"poses from pose {i - 1} (a jump between IK branches, or a wrap at a joint limit)")
            subs = min(MAX_SUBSTEPS, subs * 4 if ok else subs * 2)
        for s, nxt in enumerate(qs, 1):
            u = s / subs
            prev_u = (s - 1) / subs
            mid = _error(chain, path_targets(tol, i - 1 + 0.5 * (u + prev_u)), 0.5 * (states[-1] + nxt))
            worst_mid = max(worst_mid, mid)
            states.append(nxt)
            where.append(i - 1 + u)
            errs.append(_error(chain, path_targets(tol, i - 1 + u) if s < subs else tol.at(i), nxt))
        if worst_mid > 1.0:
            return fail(f"between poses {i - 1} and {i}: the tool leaves the tolerance between two states "
                        f"(normalized error {worst_mid:.3f})")
    Q = np.array(states)
    bad = validator.first_invalid(Q)
    if bad >= 0:
        return fail(f"near pose {where[bad]:.1f}: {validator.clearance(Q[bad]).describe(validator.margin)}")
    return Followed(True, f"poses {first}..{last} followed in {len(Q)} states", Q, np.array(where), np.array(errs),
                    worst_mid, _max_step(states))


def _max_step(states) -> float:
    return float(np.abs(np.diff(np.array(states), axis=0)).max()) if len(states) > 1 else 0.0


@dataclass
class FollowTiming:
    """t (K,) [s], qd (K, n) [rad/s], qdd (K, n) [rad/s^2] of the followed states; ok and
    reason: within the joint limits (the task's times may not be)."""

    t: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    ok: bool
    reason: str


def _derivatives(t: np.ndarray, Q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Finite-difference velocities and accelerations (K, n) of Q (K, n) at times t (K,), at rest at both ends."""
    if len(t) < 3:
        z = np.zeros_like(Q)
        return z, z
    qd = np.gradient(Q, t, axis=0)
    qd[0] = qd[-1] = 0.0
    qdd = np.gradient(qd, t, axis=0)
    return qd, qdd


def time_follow(chain: Chain, Q: np.ndarray, pose: np.ndarray, vmax: np.ndarray, amax: np.ndarray,
                speed: Optional[float] = None, times: Optional[list[float]] = None) -> FollowTiming:
    """The timing of followed states Q (K, n) [rad] at path parameters ``pose`` (K,) (module doc).

    vmax, amax : (n,) [rad/s], [rad/s^2].  speed : the tool speed [m/s] (None: as fast as the
    limits allow).  times : the path's per-pose times [s] (the task's; checked, not changed)."""
    Q = np.asarray(Q, dtype=float)
    K = len(Q)
    if K < 2:
        return FollowTiming(np.zeros(K), np.zeros_like(Q), np.zeros_like(Q), True, "a single state")
    if times is not None:
        t = np.interp(pose, np.arange(len(times)), np.asarray(times, dtype=float))
        t = t - t[0]
        qd, qdd = _derivatives(t, Q)
        over = _limit_ratio(qd, qdd, vmax, amax)
        ok = over <= 1.0 + 1e-6
        return FollowTiming(t, qd, qdd, ok, "at the task's times" + ("" if ok else
                            f": they need {over:.2f}x a joint's velocity or acceleration limit"))
    P = chain_positions(chain, Q)
    ds = np.linalg.norm(np.diff(P, axis=0), axis=1)
    dq = np.diff(Q, axis=0)
    ds = np.maximum(ds, 1e-6 * np.abs(dq).max(axis=1) + 1e-12)  # a pure rotation still moves in s
    dqds = np.abs(dq) / ds[:, None]  # (K-1, n)
    vcap = np.min(vmax[None] / np.maximum(dqds, 1e-12), axis=1)  # per step, the s-speed the joints allow
    if speed is not None:
        vcap = np.minimum(vcap, speed)
    acap = 0.5 * np.min(amax[None] / np.maximum(dqds, 1e-12), axis=1)  # half kept for the path's curvature
    v = np.zeros(K)  # the s-speed at each state, rest at both ends
    cap = np.concatenate([[0.0], np.minimum(vcap[:-1], vcap[1:]), [0.0]])
    for k in range(1, K):  # forward: accelerate within acap
        v[k] = min(cap[k], math.sqrt(v[k - 1] ** 2 + 2 * acap[k - 1] * ds[k - 1]))
    for k in range(K - 2, -1, -1):  # backward: brake within acap
        v[k] = min(v[k], math.sqrt(v[k + 1] ** 2 + 2 * acap[k] * ds[k]))
    dt = np.maximum(2 * ds / np.maximum(v[1:] + v[:-1], 1e-12), MIN_DT)
    for _ in range(40):  # stretch the steps where the finite-difference motion breaks a limit
        t = np.concatenate([[0.0], np.cumsum(dt)])
        qd, qdd = _derivatives(t, Q)
        ratio = _limit_ratios(qd, qdd, vmax, amax)  # (K,)
        over = float(ratio.max())
        if over <= 1.0:
            break
        at = np.maximum(ratio[1:], ratio[:-1])  # each step by the worse of its two states
        grow = np.where(at > 1.0, np.sqrt(at) * 1.05, 1.0)
        dt = dt * np.convolve(grow, np.ones(3) / 3, mode="same").clip(min=1.0)  # and its neighbours a little
    return FollowTiming(t, qd, qdd, bool(over <= 1.0 + 1e-6),
                        ("at the tool speed of %.3g m/s where the joint limits allow it" % speed if speed else
                         "as fast as the joint velocity and acceleration limits allow"))


def _limit_ratios(qd: np.ndarray, qdd: np.ndarray, vmax: np.ndarray, amax: np.ndarray) -> np.ndarray:
    """(K,) per state, the largest share of a joint's velocity or acceleration limit used."""
    return np.maximum(np.max(np.abs(qd) / vmax, axis=1), np.max(np.abs(qdd) / amax, axis=1))


def _limit_ratio(qd: np.ndarray, qdd: np.ndarray, vmax: np.ndarray, amax: np.ndarray) -> float:
    return float(_limit_ratios(qd, qdd, vmax, amax).max())


def chain_positions(chain: Chain, Q: np.ndarray) -> np.ndarray:
    """Tool positions (K, 3) [m] at Q (K, n)."""
    return chain.fk_jacobian(np.asarray(Q, dtype=float))[0][:, :3, 3]


def wrench_torques(chain: Chain, Q: np.ndarray, wrench) -> np.ndarray:
    """J(q)^T w (K, n) [N m] of the wrench w [N, N m] on the tool (world frame), (6,) or one
    per state (K, 6), at Q (K, n): the joint torques it takes off the holding torques."""
    J = chain.fk_jacobian(np.atleast_2d(np.asarray(Q, dtype=float)))[1]
    w = np.broadcast_to(np.asarray(wrench, dtype=float), (len(J), 6))
    return np.einsum("kin,ki->kn", J, w)


def torque_ratios(chain: Chain, dynamics, Q, Qd, Qdd, wrench) -> tuple[np.ndarray, np.ndarray]:
    """(tau (K, n) [N m], |tau| / nominal (K, n)) along the timed follow: RNEA minus J^T w."""
    tau = dynamics.torques(Q, Qd, Qdd) - wrench_torques(chain, Q, wrench)
    return tau, np.abs(tau) / dynamics.torque_limits[None]
