"""TOPP-RA timing and the arm dynamics, against references computed another way:
pinocchio on the exported URDF, the project's static gravity torques, analytic
bang-bang durations, finite differences of the samples."""
from __future__ import annotations

import json
import math

import numpy as np
import pinocchio as pin
import pytest

from tests.modules_helpers import paper_spec, table2_synthesis
from modsynth.engine import composition
from modsynth.engine.modules.combinations import gravity_torques
from modsynth.engine.motion.dynamics import ArmDynamics
from modsynth.engine.modules.mass_model import build_bodies
from modsynth.engine.motion.task_motion import plan_task
from modsynth.engine.task import base_matrix
from modsynth.engine.motion.timing import path_bounds, time_optimal, time_parameterize, velocity_limits
from modsynth.engine.task import prepare_task


@pytest.fixture(scope="module")
def arm():
    spec = paper_spec(payload_kg=0.5)
    comp = composition.compose_modules(prepare_task(spec), table2_synthesis())
    m, variants, cat = comp.as_built.mapping, comp.exported, comp.catalog
    dyn = ArmDynamics.of_composition(m, variants, cat, base_matrix(spec), spec.link_width, spec.payload_kg)
    urdf = composition.export_artifacts(prepare_task(spec), comp)["robot.urdf"]
    return spec, comp, dyn, urdf


def _urdf_rnea(urdf: str, gravity: float, names, q, qd, qdd) -> np.ndarray:
    model = pin.buildModelFromXML(urdf)
    model.gravity = pin.Motion(np.array([0.0, 0.0, -gravity, 0.0, 0.0, 0.0]))
    data = model.createData()
    x, v, a = np.zeros(model.nq), np.zeros(model.nv), np.zeros(model.nv)
    iv = []
    for j, name in enumerate(names):
        jid = model.getJointId(name)
        iq, k = model.idx_qs[jid], model.idx_vs[jid]
        if model.nqs[jid] == 2:  # continuous: (cos, sin)
            x[iq:iq + 2] = math.cos(q[j]), math.sin(q[j])
        else:
            x[iq] = q[j]
        v[k], a[k] = qd[j], qdd[j]
        iv.append(k)
    return np.asarray(pin.rnea(model, data, x, v, a))[iv]


def test_dynamics_agree_with_pinocchio_on_the_urdf_and_the_static_torques(arm):
    spec, comp, dyn, urdf = arm
    n = comp.as_built.mapping.n
    names = [f"joint_{i + 1}" for i in range(n)]
    g = comp.catalog.gravity_m_s2.value
    rng = np.random.default_rng(3)
    for q, qd, qdd in rng.uniform(-2.0, 2.0, (20, 3, n)):
        np.testing.assert_allclose(dyn(q, qd, qdd), _urdf_rnea(urdf, g, names, q, qd, qdd), atol=1e-6)
    bodies = build_bodies(comp.as_built.mapping, comp.exported, comp.catalog, spec.link_width, spec.payload_kg)
    Q = rng.uniform(-np.pi, np.pi, (20, n))
    static = gravity_torques(bodies, comp.as_built.mapping.dh, Q, base_matrix(spec), g)
    np.testing.assert_allclose(dyn.torques(Q, 0 * Q, 0 * Q), static, atol=1e-6)


def _check_samples(tp, vmax, amax, tol=1e-6):
    dt = np.diff(tp.t)
    assert tp.t[0] == 0.0 and np.all(dt > 0)
    assert np.max(np.abs(np.diff(tp.q, axis=0))) <= math.radians(1.0) + 1e-12
    v = np.diff(tp.q, axis=0) / dt[:, None]
    a = np.diff(v, axis=0) / (0.5 * (dt[1:] + dt[:-1]))[:, None]
    assert np.all(np.abs(v) <= vmax * (1 + tol)) and np.all(np.abs(tp.qd) <= vmax * (1 + tol))
    assert np.all(np.abs(a) <= amax * (1 + tol) + 1e-9) and np.all(np.abs(tp.qdd) <= amax * (1 + tol))
    assert np.all(tp.qd[0] == 0) and np.all(tp.qd[-1] == 0)  # rest to rest


def test_straight_move_takes_the_bang_bang_time():
    vmax, amax = np.array([1.0, 0.5]), np.array([2.0, 2.0])
    path = np.array([[0.0, 0.0], [2.0, 0.3]])  # joint 0: 2 rad at 1 rad/s -> 2 + 1/2 s
    tp = time_optimal(path, vmax, amax)
    _check_samples(tp, vmax, amax)
    assert tp.duration == pytest.approx(2.5, rel=2e-3)
    assert tp.bound == pytest.approx(2.5, rel=1e-9) and tp.velocity_bound == pytest.approx(2.0, rel=1e-9)
    np.testing.assert_array_equal(tp.q[[0, -1]], path)
    # the rest-to-rest trapezoid of the same line is the same time
    assert tp.rest_to_rest == pytest.approx(float(time_parameterize(path, vmax, amax)[0][-1]))


def test_waypoints_are_not_stops():
    """Through waypoints in free space the smooth timing beats rest at every waypoint."""
    vmax, amax = velocity_limits("HHL"), 2.0
    path = np.array([[0.0, 0.0, 0.0], [0.8, 0.5, -0.2], [1.6, 0.4, 0.3], [2.2, -0.2, 0.5]])
    tp = time_optimal(path, vmax, amax)
    _check_samples(tp, vmax, amax)
    assert tp.method == "spline" and tp.duration < 0.8 * tp.rest_to_rest
    assert tp.bound <= tp.duration <= 1.25 * tp.bound


def test_torque_limits_bind_and_hold(arm):
    spec, comp, dyn, urdf = arm
    n = comp.as_built.mapping.n
    q0, q1 = np.array(comp.as_built.theta[0]), np.array(comp.as_built.theta[2])
    vmax, amax = velocity_limits(comp.exported), 20.0  # a high acceleration limit: torque binds
    free = time_optimal(np.stack([q0, q1]), vmax, amax)
    grav = np.abs(dyn.torques(free.q, 0 * free.q, 0 * free.q)).max(axis=0)
    tight = ArmDynamics(comp.as_built.mapping.dh, base_matrix(spec),
                        build_bodies(comp.as_built.mapping, comp.exported, comp.catalog, spec.link_width,
                                     spec.payload_kg), comp.catalog.gravity_m_s2.value, grav + 0.05)
    free_tau = np.abs(tight.torques(free.q, free.qd, free.qdd)).max(axis=0)
    assert np.any(free_tau > tight.torque_limits)  # without the torque limit they are exceeded
    tp = time_optimal(np.stack([q0, q1]), vmax, amax, dynamics=tight)
    _check_samples(tp, vmax, amax)
    assert tp.duration > free.duration
    names = [f"joint_{i + 1}" for i in range(n)]
    g = comp.catalog.gravity_m_s2.value
    for k in range(0, len(tp.q), 5):  # torques by pinocchio on the URDF, not the timing's model
        tau = _urdf_rnea(urdf, g, names, tp.q[k], tp.qd[k], tp.qdd[k])
        assert np.all(np.abs(tau) <= tight.torque_limits * (1 + 1e-6)), (k, tau, tight.torque_limits)
    assert tp.peak_torque_ratio <= 1 + 1e-9


def test_bounds_rest_where_a_joint_reverses():
    q = np.concatenate([np.linspace(0, 1, 101), np.linspace(1, 0.5, 51)[1:]])[:, None]
    v, va = path_bounds(q, np.array([1.0]), 2.0)
    assert v == pytest.approx(1.5)
    # 1 rad out: 1 + 0.5 s; 0.5 rad back: 0.5 + 0.5 s
    assert va == pytest.approx(2.5)


def test_single_point_is_at_rest():
    tp = time_optimal(np.array([[0.1, 0.2]]), np.ones(2))
    assert tp.duration == 0.0 and tp.q.shape == (1, 2) and tp.method == "at rest"


def _limited(comp, spec, limits) -> ArmDynamics:
    m = comp.as_built.mapping
    return ArmDynamics(m.dh, base_matrix(spec), build_bodies(m, comp.exported, comp.catalog, spec.link_width,
                                                             spec.payload_kg),
                       comp.catalog.gravity_m_s2.value, np.asarray(limits, dtype=float))


def test_planning_keeps_to_states_the_actuators_hold(arm):
    """Joint 2's nominal torque (3 N m here) holds both TSLs at rest but not the straight
    line between them (by pinocchio on the URDF): the planned, timed path goes around,
    and its torques (RNEA on the URDF) stay within the limits."""
    spec, comp, dyn, urdf = arm
    n, g = comp.as_built.mapping.n, comp.catalog.gravity_m_s2.value
    names = [f"joint_{i + 1}" for i in range(n)]
    Q = np.array(comp.as_built.theta)[[0, 1]]
    limits = np.array([12.0, 3.0, 3.6])
    line = Q[0] + np.linspace(0.0, 1.0, 101)[:, None] * (Q[1] - Q[0])
    static = np.array([_urdf_rnea(urdf, g, names, q, 0 * q, 0 * q) for q in line])
    assert np.all(np.abs(static[[0, -1]]) <= limits) and np.any(np.abs(static) > limits)
    planning, text = plan_task(prepare_task(spec), comp.as_built.mapping.dh, Q, velocity_limits(comp.exported),
                               time_budget_s=3.0, dynamics=_limited(comp, spec, limits))
    assert planning["ok"], planning
    seg = json.loads(text)["segments"][0]
    for p in seg["points"]:
        q = np.array(p["q"])
        assert np.all(np.abs(_urdf_rnea(urdf, g, names, q, 0 * q, 0 * q)) <= limits * (1 + 1e-9))
        tau = _urdf_rnea(urdf, g, names, q, np.array(p["qd"]), np.array(p["qdd"]))
        assert np.all(np.abs(tau) <= limits * (1 + 1e-6)), (p, tau)
    assert seg["timing"]["peak_torque_ratio"] <= 1 + 1e-6


def test_a_tsl_the_actuators_cannot_hold_fails_the_motion(arm):
    spec, comp, dyn, urdf = arm
    Q = np.array(comp.as_built.theta)[[0, 1]]  # TSL 1 needs 2.97 N m at joint 2 at rest
    planning, _ = plan_task(prepare_task(spec), comp.as_built.mapping.dh, Q, velocity_limits(comp.exported),
                            time_budget_s=1.0, dynamics=_limited(comp, spec, [12.0, 2.9, 3.6]))
    assert not planning["ok"]
    assert "joint 2 needs 1.025x its nominal torque" in planning["segments"][0]["reason"]


def test_an_earlier_path_is_a_candidate_and_reversal_keeps_the_torques(arm):
    spec, comp, dyn, urdf = arm
    vmax, amax = velocity_limits(comp.exported), 2.0
    q0, q1 = np.array(comp.as_built.theta[0]), np.array(comp.as_built.theta[2])
    detour = np.stack([q0, 0.5 * (q0 + q1) + np.array([0.6, -0.5, 0.4]), q1])
    straight = time_optimal(np.stack([q0, q1]), vmax, amax, dynamics=dyn)
    tp = time_optimal(detour, vmax, amax, dynamics=dyn, alternatives=[np.stack([q0, q1])])
    assert tp.method.endswith("(an earlier path)") and tp.duration == pytest.approx(straight.duration, rel=1e-9)
    # the reversed trajectory q(T - t) has the same torques: the same time-optimal duration
    there = time_optimal(detour, vmax, amax, dynamics=dyn)
    back = time_optimal(detour[::-1], vmax, amax, dynamics=dyn)
    assert back.duration == pytest.approx(there.duration, rel=2e-3)


def test_last_resort_trapezoid_is_rest_to_rest_within_the_limits(arm):
    from modsynth.engine.motion.timing import _trapezoid

    spec, comp, dyn, urdf = arm
    vmax = velocity_limits(comp.exported)
    amax, fast = np.full(len(vmax), 2.0), np.full(len(vmax), 20.0)
    a, b = np.array(comp.as_built.theta[0]), np.array(comp.as_built.theta[2])
    t, q, qd, qdd, ratio = _trapezoid(a, b, vmax, amax, None, math.radians(1.0))
    assert ratio is None and t[-1] == pytest.approx(time_parameterize(np.stack([a, b]), vmax, amax)[0][-1])
    np.testing.assert_allclose(np.gradient(q, t, axis=0)[1:-1], qd[1:-1], atol=0.05 * vmax.max())
    _check_samples(type("T", (), {"t": t, "q": q, "qd": qd, "qdd": qdd}), vmax, amax)
    grav = np.abs(dyn.torques(q, 0 * q, 0 * q)).max(axis=0)
    tight = _limited(comp, spec, grav + 0.02)
    names = [f"joint_{i + 1}" for i in range(comp.as_built.mapping.n)]
    g = comp.catalog.gravity_m_s2.value
    free = _trapezoid(a, b, vmax, fast, None, math.radians(1.0))
    tau = np.array([_urdf_rnea(urdf, g, names, *x) for x in zip(*free[1:4])])
    assert np.any(np.abs(tau) > tight.torque_limits)  # a high acceleration limit: torque binds
    held = _trapezoid(a, b, vmax, fast, tight, math.radians(1.0))
    tau = np.array([_urdf_rnea(urdf, g, names, *x) for x in zip(*held[1:4])])
    assert held[0][-1] > free[0][-1] and held[4] <= 1 + 1e-9
    assert np.all(np.abs(tau) <= tight.torque_limits * (1 + 1e-6))
