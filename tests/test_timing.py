"""Trapezoidal time parameterization: limits, analytic durations, waypoints kept."""
from __future__ import annotations

import math

import numpy as np
import pytest

from modsynth.engine.motion.timing import time_parameterize, velocity_limits


def test_no_load_speeds():
    v = velocity_limits("HLH")
    np.testing.assert_allclose(v, [12.2 * 2 * math.pi / 60, 20.3 * 2 * math.pi / 60, 12.2 * 2 * math.pi / 60])
    with pytest.raises(ValueError, match="units"):
        velocity_limits("HX")


def test_random_path_respects_limits_and_keeps_waypoints():
    rng = np.random.default_rng(7)
    path = rng.uniform(-2, 2, (6, 4))
    path[3] = path[2]  # a repeated waypoint is a zero-length segment
    vmax = velocity_limits("HHLL")
    t, q = time_parameterize(path, vmax, 1.5)
    dt = np.diff(t)
    assert t[0] == 0.0 and np.all(dt > 0)
    speed = np.abs(np.diff(q, axis=0)) / dt[:, None]
    assert np.all(speed <= vmax * (1 + 1e-9))
    assert np.max(np.abs(np.diff(q, axis=0))) <= math.radians(1.0) + 1e-12
    for w in path:  # every waypoint is a timed point
        assert np.min(np.linalg.norm(q - w, axis=1)) == 0.0
    np.testing.assert_array_equal(q[0], path[0])
    np.testing.assert_array_equal(q[-1], path[-1])


def test_trapezoid_duration_is_analytic():
    # joint 0 limits: 2 rad at 1 rad/s, 2 rad/s^2 -> cruise; T = D/v + v/a = 2.5 s
    t, _ = time_parameterize(np.array([[0.0, 0.0], [2.0, 0.1]]), np.array([1.0, 1.0]), 2.0)
    assert t[-1] == pytest.approx(2.5, rel=1e-12)
    # short move: never reaches v; T = 2 sqrt(D / a)
    t, _ = time_parameterize(np.array([[0.0], [0.1]]), np.array([1.0]), 2.0)
    assert t[-1] == pytest.approx(2 * math.sqrt(0.1 / 2.0), rel=1e-12)


def test_synchronized_joints_arrive_together_and_accel_bounded():
    path = np.array([[0.0, 0.0], [1.0, -0.25]])
    t, q = time_parameterize(path, np.array([0.5, 0.5]), 1.0, max_step=1e-3)
    # all joints on the same s(t): q stays on the straight line
    s = q[:, 0]
    np.testing.assert_allclose(q[:, 1], -0.25 * s, atol=1e-12)
    # mid-interval velocities and their changes: |a| <= amax (finite differences)
    v = np.diff(q[:, 0]) / np.diff(t)
    tm = 0.5 * (t[1:] + t[:-1])
    acc = np.diff(v) / np.diff(tm)
    assert np.max(np.abs(acc)) <= 1.0 * (1 + 1e-3)


def test_single_point_and_bad_input():
    t, q = time_parameterize(np.array([[0.1, 0.2]]), np.array([1.0, 1.0]))
    np.testing.assert_array_equal(t, [0.0])
    np.testing.assert_array_equal(q, [[0.1, 0.2]])
    with pytest.raises(ValueError, match="vmax"):
        time_parameterize(np.zeros((2, 2)), np.ones(3))
