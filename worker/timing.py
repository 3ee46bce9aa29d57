"""Time parameterization of joint-space paths under per-joint velocity and acceleration limits.

Each straight segment between two waypoints is followed rest to rest with a
trapezoidal (or, when short, triangular) profile of the path parameter s in [0, 1]; the
joints are synchronized because they all follow the same s(t), scaled so that the most
constrained joint meets its velocity and acceleration limits.  Stopping at every
waypoint keeps the motion exactly on the checked polyline.

Velocity limits come from the actuators' no-load speeds (:data:`NO_LOAD_RPM`):
KA-75+ (Heavy) 12.2 rpm, KA-58 (Light) 20.3 rpm.
"""
from __future__ import annotations

import math
from typing import Mapping, Optional, Sequence

import numpy as np

NO_LOAD_RPM = {"H": 12.2, "L": 20.3}  # KA-75+ (Heavy), KA-58 (Light)
DEFAULT_ACCELERATION = 2.0  # [rad/s^2] per joint unless configured
MAX_STEP = math.radians(1.0)  # [rad] largest joint step between timed points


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
