"""Time parameterization of joint-space paths under per-joint velocity and acceleration limits.

:func:`time_optimal` (the planning stage's timing) shortcuts a planned polyline (random
partial shortcuts from a few seeds, then straight to the farthest visible waypoint; and
the vertex shortcut alone), lays a natural cubic spline through each polyline's
waypoints (chord-length parameter) and times it with TOPP-RA (``toppra``: time-optimal under
the velocity, acceleration and, given the arm's :class:`engine.motion.dynamics.ArmDynamics`,
nominal-torque limits, over every grid interval), rest to rest (the TSLs).  The timed path is
sampled so that no joint moves more than 1 deg between samples, and every sample is re-checked
by the validator (smoothing leaves the checked polyline); splines pulled towards their
polyline (extra points near its corners) are candidates too, and the fastest valid
candidate wins.  As a last resort the polyline is timed rest to rest at every
waypoint.  Each result carries its velocity bound (the largest joint distance over the
velocity limit) and its velocity-and-acceleration bound along its own path
(:func:`path_bounds`).

:func:`time_parameterize` (the former timing, the baseline): each straight segment is
followed rest to rest by a trapezoidal (or triangular) profile of one path parameter
s(t) in [0, 1], scaled to the most constrained joint; it stays on the checked polyline.
Velocity limits: the actuators' no-load speeds (:data:`NO_LOAD_RPM`), KA-75+ (Heavy)
12.2 rpm, KA-58 (Light) 20.3 rpm.
"""
from __future__ import annotations

import logging
import math
from dataclasses import dataclass
from typing import Mapping, Optional, Sequence

import numpy as np

from modsynth.engine.motion.planning import any_invalid, densify

NO_LOAD_RPM = {"H": 12.2, "L": 20.3}  # KA-75+ (Heavy), KA-58 (Light)
DEFAULT_ACCELERATION = 2.0  # [rad/s^2] per joint unless configured
MAX_STEP = math.radians(1.0)  # [rad] largest joint step between timed points
SHORTCUT_SEEDS = 3  # random partial-shortcut runs whose polylines are timed (the fastest wins)


def velocity_limits(units: Sequence[str], rpm: Optional[Mapping[str, float]] = None) -> np.ndarray:
    """Per-joint velocity limits (n,) [rad/s] from unit kinds, each "H" or "L".

    rpm : no-load speed [rpm] per kind (a catalog's); default :data:`NO_LOAD_RPM`.
    """
    rpm = NO_LOAD_RPM if rpm is None else rpm
    bad = [u for u in units if u not in rpm]
    if bad:
        raise ValueError(f"units must be among {sorted(rpm)}, got {bad}")
    return np.array([rpm_to_rad_s(rpm[u]) for u in units])


def rpm_to_rad_s(rpm: float) -> float:
    """Angular speed [rad/s] of ``rpm`` revolutions per minute."""
    return float(rpm) * 2.0 * math.pi / 60.0


def _profile(delta: np.ndarray, vmax: np.ndarray, amax: np.ndarray) -> tuple[float, float, float]:
    """Trapezoid in s for one segment: (s_dot peak [1/s], s_ddot [1/s^2], duration [s])."""
    moving = np.abs(delta) > 0
    sd = float(np.min(vmax[moving] / np.abs(delta[moving])))
    sdd = float(np.min(amax[moving] / np.abs(delta[moving])))
    if sd * sd / sdd >= 1.0:  # triangular: never reaches sd
        sd = math.sqrt(sdd)
        return sd, sdd, 2.0 / sd
    return sd, sdd, 1.0 / sd + sd / sdd


def _time_at(s: np.ndarray, sd: float, sdd: float, T: float) -> np.ndarray:
    """Time [s] at which the profile reaches path parameters s (M,) in [0, 1]."""
    s_acc = 0.5 * sd * sd / sdd
    t_acc = sd / sdd
    return np.where(s <= s_acc, np.sqrt(2.0 * s / sdd),
                    np.where(s >= 1.0 - s_acc, T - np.sqrt(np.maximum(2.0 * (1.0 - s) / sdd, 0.0)),
                             t_acc + (s - s_acc) / sd))


def time_parameterize(path: np.ndarray, vmax: np.ndarray, amax=DEFAULT_ACCELERATION,
                      max_step: float = MAX_STEP) -> tuple[np.ndarray, np.ndarray]:
    """Timestamps for a joint-space polyline.

    path : (K, n) [rad] waypoints.  vmax : (n,) [rad/s] velocity limits.
    amax : scalar or (n,) [rad/s^2] acceleration limits.  max_step [rad]: the segments
    are sampled so that no joint moves more than this between consecutive points.
    Returns (t (M,) [s] non-decreasing from 0, q (M, n) [rad]); every waypoint is among
    the points, and on every interval |dq_j| / dt <= vmax_j.
    """
    path = np.atleast_2d(np.asarray(path, dtype=float))
    K, n = path.shape
    vmax = np.asarray(vmax, dtype=float)
    amax = np.broadcast_to(np.asarray(amax, dtype=float), (n,))
    if vmax.shape != (n,):
        raise ValueError(f"vmax must have shape ({n},), got {vmax.shape}")
    if np.any(vmax <= 0) or np.any(amax <= 0):
        raise ValueError("vmax and amax must be positive")
    ts, qs = [np.zeros(1)], [path[:1]]
    t0 = 0.0
    for a, b in zip(path[:-1], path[1:]):
        delta = b - a
        if not np.any(np.abs(delta) > 0):
            continue
        sd, sdd, T = _profile(delta, vmax, amax)
        k = max(1, math.ceil(float(np.max(np.abs(delta))) / max_step))
        s = np.arange(1, k + 1) / k
        t = _time_at(s, sd, sdd, T)
        t[-1] = T
        ts.append(t0 + t)
        qs.append(a + s[:, None] * delta)
        qs[-1][-1] = b
        t0 += T
    return np.concatenate(ts), np.vstack(qs)


def bang_bang_time(distance: np.ndarray, vmax: np.ndarray, amax: np.ndarray) -> np.ndarray:
    """Least time [s] to move ``distance`` [rad] from rest to rest with |v| <= vmax [rad/s]
    and |a| <= amax [rad/s^2] (trapezoid, or triangle when short); arrays broadcast."""
    D, v, a = (np.asarray(x, dtype=float) for x in (distance, vmax, amax))
    return np.where(D >= v * v / a, D / v + v / a, 2.0 * np.sqrt(np.maximum(D, 0.0) / a))


def path_bounds(q: np.ndarray, vmax: np.ndarray, amax) -> tuple[float, float]:
    """(velocity bound [s], velocity-and-acceleration bound [s]) of a path densely sampled
    as q (M, n) [rad], traversed from rest to rest.

    The velocity bound is max_j D_j / vmax_j, D_j joint j's distance along the path (its
    total variation).  The velocity-and-acceleration bound: joint j is at rest wherever it
    reverses, so each of its monotone runs is a rest-to-rest move of at least
    :func:`bang_bang_time`; no timing of this path beats the largest sum over the joints."""
    q = np.atleast_2d(np.asarray(q, dtype=float))
    n = q.shape[1]
    vmax = np.asarray(vmax, dtype=float)
    amax = np.broadcast_to(np.asarray(amax, dtype=float), (n,))
    dq = np.diff(q, axis=0)
    v_bound, va_bound = 0.0, 0.0  # [s]
    for j in range(n):
        d = dq[:, j][dq[:, j] != 0.0]
        v_bound = max(v_bound, float(np.abs(d).sum() / vmax[j]))
        if len(d) == 0:
            continue
        run = np.concatenate([[0], np.cumsum(np.sign(d[1:]) != np.sign(d[:-1]))])  # monotone run index
        runs = np.bincount(run, weights=np.abs(d))
        va_bound = max(va_bound, float(bang_bang_time(runs, vmax[j], amax[j]).sum()))
    return v_bound, va_bound


@dataclass
class TimedPath:
    """A timed trajectory from rest to rest (one planned segment).

    t : (M,) [s] from 0; q (M, n) [rad], qd (M, n) [rad/s], qdd (M, n) [rad/s^2] at t,
    no joint moving more than ``max_step`` between samples.  duration [s].
    velocity_bound, bound : :func:`path_bounds` of q [s].  rest_to_rest [s]: the
    polyline by :func:`time_parameterize`.  method : how the path was made ("spline",
    "spline, corner points 0.25 (shortcut 1)", "polyline, rest at every waypoint", ...).
    peak_torque_ratio : max |tau| / nominal along the samples (None without dynamics).
    waypoints : the polyline (K, n) the path follows."""

    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    duration: float
    velocity_bound: float
    bound: float
    rest_to_rest: float
    method: str
    peak_torque_ratio: Optional[float]
    waypoints: np.ndarray
    note: str = ""

    def summary(self) -> dict:
        """The JSON-able report of this timing (for result.json and paths.json)."""
        return {"duration_s": self.duration, "velocity_bound_s": self.velocity_bound,
                "velocity_acceleration_bound_s": self.bound, "rest_to_rest_s": self.rest_to_rest,
                "method": self.method, "peak_torque_ratio": self.peak_torque_ratio,
                "waypoints": len(self.waypoints), "note": self.note}


def shortcut(path: np.ndarray, validator, max_step: float = MAX_STEP) -> np.ndarray:
    """Waypoints (K', n) of ``path`` (K, n): from each kept waypoint, straight to the
    farthest later one whose straight connection is valid at every ``max_step`` state."""
    path = np.atleast_2d(np.asarray(path, dtype=float))
    if validator is None or len(path) <= 2:
        return path
    out, i = [0], 0
    while i < len(path) - 1:
        j = len(path) - 1
        while j > i + 1 and any_invalid(validator, densify(path[[i, j]], max_step)):
            j -= 1
        out.append(j)
        i = j
    return path[out]


def partial_shortcuts(path: np.ndarray, validator, tries: int, seed: int = 0,
                      max_step: float = MAX_STEP) -> np.ndarray:
    """OMPL-style partial shortcuts: ``tries`` times, two random points on the polyline
    (K, n) (uniform in its length), joined straight when every ``max_step`` state of the
    join is valid; the waypoints in between are dropped.  Seeded: repeatable."""
    path = np.atleast_2d(np.asarray(path, dtype=float))
    if validator is None or len(path) <= 2:
        return path
    rng = np.random.default_rng(seed)
    for _ in range(tries):
        seg = np.linalg.norm(np.diff(path, axis=0), axis=1)
        cum = np.concatenate([[0.0], np.cumsum(seg)])
        s1, s2 = np.sort(rng.uniform(0.0, cum[-1], 2))
        i1, i2 = (int(min(np.searchsorted(cum, s, side="right") - 1, len(seg) - 1)) for s in (s1, s2))
        if i1 == i2 or seg[i1] <= 0 or seg[i2] <= 0:
            continue
        p1 = path[i1] + (s1 - cum[i1]) / seg[i1] * (path[i1 + 1] - path[i1])
        p2 = path[i2] + (s2 - cum[i2]) / seg[i2] * (path[i2 + 1] - path[i2])
        if not any_invalid(validator, densify(np.stack([p1, p2]), max_step)):
            path = np.vstack([path[:i1 + 1], p1, p2, path[i2 + 1:]])
    return path


def _corner_points(path: np.ndarray, r: float) -> np.ndarray:
    """The polyline with two extra points on each edge at fraction r from its ends: a
    spline through them follows the edges and turns only near the waypoints."""
    pts = [path[0]]
    for a, b in zip(path[:-1], path[1:]):
        pts += [a + r * (b - a), b - r * (b - a), b]
    return np.array(pts)


def _topp(wp: np.ndarray, vmax: np.ndarray, amax: np.ndarray, dynamics, grid: int):
    """TOPP-RA of the cubic spline through waypoints wp (K, n), rest to rest: the
    trajectory (callable of t, derivative order) and its duration [s], or None."""
    import toppra
    import toppra.algorithm as algo
    import toppra.constraint as con

    logging.getLogger("toppra").setLevel(logging.ERROR)  # an infeasible candidate is a result, not news
    ss = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(wp, axis=0), axis=1))])
    path = toppra.SplineInterpolator(ss, wp, bc_type="natural")
    # interpolation: the constraints hold on the whole grid interval, not at its ends only,
    # so little is left for _within_limits' stretch (which slows the whole path)
    scheme = con.DiscretizationType.Interpolation
    cons = [con.JointVelocityConstraint(np.stack([-vmax, vmax], axis=1)),
            con.JointAccelerationConstraint(np.stack([-amax, amax], axis=1), discretization_scheme=scheme)]
    if dynamics is not None:
        lim = dynamics.torque_limits
        cons.append(con.JointTorqueConstraint(dynamics, np.stack([-lim, lim], axis=1), np.zeros(len(lim)),
                                              discretization_scheme=scheme))
    gridpoints = np.union1d(np.linspace(0.0, ss[-1], grid), ss)
    traj = algo.TOPPRA(cons, path, gridpoints=gridpoints, parametrizer="ParametrizeConstAccel").compute_trajectory(0, 0)
    if traj is None or not np.isfinite(traj.duration) or traj.duration <= 0:
        return None
    return traj, float(traj.duration)


def _sample(traj, duration: float, wp: np.ndarray, vmax: np.ndarray, max_step: float):
    """(t, q, qd, qdd) of ``traj`` at uniform times, no joint step above max_step; the
    first and last q exactly the waypoints' ends, at rest."""
    m = max(2, math.ceil(duration * float(np.max(vmax)) * 1.05 / max_step) + 1)
    while True:
        t = np.linspace(0.0, duration, m)
        q = np.atleast_2d(traj(t))
        if np.max(np.abs(np.diff(q, axis=0))) <= max_step:
            break
        m *= 2
    qd, qdd = np.atleast_2d(traj(t, 1)), np.atleast_2d(traj(t, 2))
    q[0], q[-1] = wp[0], wp[-1]
    qd[0], qd[-1] = 0.0, 0.0
    return t, q, qd, qdd


def _within_limits(t, q, qd, qdd, vmax, amax, dynamics):
    """Stretch time by the least factor k >= 1 that brings the samples, and the finite
    differences between them, within the velocity and acceleration limits (TOPP-RA
    enforces them over its grid, the samples lie between) and, where gravity alone is
    within them, the torques; returns the samples and the peak torque ratio."""
    dt = np.diff(t)
    v_fd = np.diff(q, axis=0) / dt[:, None]  # chord velocities, at the interval midpoints
    a_fd = np.diff(v_fd, axis=0) / (0.5 * (dt[1:] + dt[:-1]))[:, None] if len(dt) > 1 else np.zeros((1, q.shape[1]))
    k = max(1.0, float(np.max(np.abs(qd) / vmax)), float(np.max(np.abs(v_fd) / vmax)),
            math.sqrt(float(np.max(np.abs(qdd) / amax))), math.sqrt(float(np.max(np.abs(a_fd) / amax))))
    if dynamics is None:
        return k * t, q, qd / k, qdd / (k * k), None
    lim = dynamics.torque_limits
    grav = dynamics.torques(q, 0 * qd, 0 * qdd)  # (M, n) at rest
    room = lim - np.abs(grav)
    tau = dynamics.torques(q, qd / k, qdd / (k * k))
    ratio = float(np.max(np.abs(tau) / lim))
    if ratio > 1.0 + 1e-9 and np.all(room > 0):  # else stretching cannot help against gravity
        # tau - g = M qdd + C qd scales as 1/s^2 when time stretches by s: bisect on that
        moving = tau - grav
        lo, hi = k, k * math.sqrt(max(1.0, float(np.max(np.abs(moving) / room))))
        for _ in range(20):
            mid = 0.5 * (lo + hi)
            lo, hi = (lo, mid) if float(np.max(np.abs(grav + moving * (k / mid) ** 2) / lim)) <= 1.0 else (mid, hi)
        k, ratio = hi, float(np.max(np.abs(dynamics.torques(q, qd / hi, qdd / (hi * hi))) / lim))
    return k * t, q, qd / k, qdd / (k * k), ratio


def time_optimal(path: np.ndarray, vmax: np.ndarray, amax=DEFAULT_ACCELERATION, validator=None,
                 dynamics=None, max_step: float = MAX_STEP, grid: int = 200,
                 shortcut_tries: int = 100, recheck=None, alternatives: Sequence[np.ndarray] = ()) -> TimedPath:
    """Smooth, time-optimal timing of a planned joint-space path, rest to rest.

    path : (K, n) [rad] waypoints (a planner's collision-free polyline).  vmax : (n,)
    [rad/s]; amax : scalar or (n,) [rad/s^2]; validator : a
    :class:`engine.motion.validity.StateValidator` (None: no shortcut and no re-check);
    dynamics : :class:`engine.motion.dynamics.ArmDynamics` for the nominal-torque limits (None:
    none); max_step [rad]: the largest joint step between samples (the dense re-check's
    resolution); grid : TOPP-RA grid points per spline; shortcut_tries : random partial
    shortcuts (:func:`partial_shortcuts`) before the vertex shortcut; recheck : the
    validator of the timed samples (default ``validator``; a looser one lets the smoothed
    path leave the shortcuts' margin); alternatives : other valid polylines (K', n)
    between the same ends (e.g. an earlier segment's path reversed: the same torques).
    The fastest candidate (module docstring) whose samples are all valid is returned.
    """
    recheck = validator if recheck is None else recheck
    path = np.atleast_2d(np.asarray(path, dtype=float))
    n = path.shape[1]
    vmax = np.asarray(vmax, dtype=float)
    amax = np.broadcast_to(np.asarray(amax, dtype=float), (n,)).copy()
    t_old, q_old = time_parameterize(path, vmax, amax, max_step)
    keep = np.concatenate([[True], np.any(np.diff(path, axis=0) != 0.0, axis=1)])
    if keep.sum() < 2:
        z = np.zeros_like(path[:1])
        return TimedPath(np.zeros(1), path[:1], z, z, 0.0, 0.0, 0.0, 0.0, "at rest", None, path[:1])
    # shortest is not fastest: several shortcut polylines (random partial shortcuts from
    # SHORTCUT_SEEDS, and the vertex shortcut alone; by the planner's validator and by the
    # looser recheck), each splined as it is and hugging its corners; the fastest wins
    polylines = []
    for chk in [validator] + ([recheck] if recheck is not validator else []):
        polylines += [shortcut(partial_shortcuts(path[keep], chk, shortcut_tries, seed=k, max_step=max_step),
                               chk, max_step) for k in range(SHORTCUT_SEEDS)] + [shortcut(path[keep], chk, max_step)]
    own = len(polylines)
    polylines += [np.atleast_2d(np.asarray(a, dtype=float)) for a in alternatives]
    wp = polylines[0]
    best = None
    for k, poly in enumerate(polylines):
        if any(np.array_equal(p, poly) for p in polylines[:k]):
            continue  # timed already (only a strictly faster candidate replaces the best)
        candidates = [("spline", poly)]
        if len(poly) > 2:
            candidates += [(f"spline, corner points {r:g}", _corner_points(poly, r)) for r in (0.25, 0.1)]
        for method, pts in candidates:
            timed = _timed(pts, vmax, amax, dynamics, max_step, grid)
            if timed is not None and (best is None or timed[0][-1] < best[0][0][-1]) and \
                    (recheck is None or not any_invalid(recheck, timed[1])):
                best = (timed, method + (f" (shortcut {k})" if 0 < k < own else " (an earlier path)" if k else ""), poly)
    if best is not None:
        return _result(best[0], best[1], best[2], vmax, amax, float(t_old[-1]))
    # last resort: the shortcut polyline, rest at every waypoint; a piece TOPP-RA cannot
    # time, or whose samples leave the margin between the validated max_step states, gets
    # the trapezoid (its samples are those states), stretched to the torques
    pieces = []
    for k in range(len(wp) - 1):
        piece = _timed(wp[k:k + 2], vmax, amax, dynamics, max_step, grid)
        ok = piece is not None and (recheck is None or not any_invalid(recheck, piece[1]))
        pieces.append(piece if ok else _trapezoid(wp[k], wp[k + 1], vmax, amax, dynamics, max_step))
    return _result(_concatenate(pieces), "polyline, rest at every waypoint", wp, vmax, amax, float(t_old[-1]))


def _trapezoid(a: np.ndarray, b: np.ndarray, vmax, amax, dynamics, max_step: float):
    """(t, q, qd, qdd, torque ratio) of a -> b (n,) [rad] by :func:`time_parameterize`'s trapezoid."""
    delta = b - a
    sd, sdd, T = _profile(delta, vmax, amax)
    k = max(1, math.ceil(float(np.max(np.abs(delta))) / max_step))
    s = np.arange(k + 1) / k
    t = _time_at(s, sd, sdd, T)
    t[-1] = T
    s_dot = np.minimum.reduce([sdd * t, np.full_like(t, sd), sdd * (T - t)])
    s_ddot = np.where(sdd * t < sd, sdd, np.where(sdd * (T - t) < sd, -sdd, 0.0))
    s_dot[[0, -1]] = 0.0
    return _within_limits(t, a + s[:, None] * delta, s_dot[:, None] * delta, s_ddot[:, None] * delta,
                          vmax, amax, dynamics)


def _timed(pts, vmax, amax, dynamics, max_step, grid):
    """(t, q, qd, qdd, peak torque ratio) of TOPP-RA on the spline through pts, or None."""
    try:
        out = _topp(pts, vmax, amax, dynamics, grid)
    except Exception:  # toppra raises on infeasible or degenerate problems; the next candidate serves
        out = None
    if out is None:
        return None
    return _within_limits(*_sample(out[0], out[1], pts, vmax, max_step), vmax, amax, dynamics)


def _concatenate(pieces):
    """Samples of rest-to-rest pieces one after the other."""
    t, q, qd, qdd, ratio = [pieces[0][0]], [pieces[0][1]], [pieces[0][2]], [pieces[0][3]], [pieces[0][4]]
    for p in pieces[1:]:
        t.append(t[-1][-1] + p[0][1:])
        q.append(p[1][1:]), qd.append(p[2][1:]), qdd.append(p[3][1:]), ratio.append(p[4])
    peak = None if ratio[0] is None else max(ratio)
    return np.concatenate(t), np.vstack(q), np.vstack(qd), np.vstack(qdd), peak


def _result(timed, method, wp, vmax, amax, rest_to_rest, note="") -> TimedPath:
    t, q, qd, qdd, ratio = timed
    v_bound, bound = path_bounds(q, vmax, amax)
    return TimedPath(t, q, qd, qdd, float(t[-1]), v_bound, bound, rest_to_rest, method, ratio, wp, note)
