"""IK: chain FK against yourdfpy and the DH kinematics, solutions checked by independent FK."""
from __future__ import annotations

import time

import numpy as np
import pytest
import yourdfpy

from tests.planning_reference import dh_frames
from modsynth.engine.motion.chain import Chain
from modsynth.engine.motion.ik import solve_ik
from modsynth.engine.motion.tracik import tracik_available, tracik_urdf

DH6 = np.array([[0.0, np.pi / 2, 0.3], [0.35, 0.0, 0.0], [0.05, np.pi / 2, 0.0],
                [0.0, -np.pi / 2, 0.3], [0.0, np.pi / 2, 0.0], [0.0, 0.0, 0.1]])
TABLE2_DH = np.array([[0.0, 1.0367, 0.25], [0.3, 1.0624, 0.0], [0.3, 0.0, 0.0]])

URDF = """<?xml version="1.0"?>
<robot name="odd">
  <link name="base"/><link name="l1"/><link name="l2"/><link name="l3"/><link name="mount"/><link name="tip"/>
  <joint name="j1" type="revolute"><parent link="base"/><child link="l1"/>
    <origin xyz="0 0 0.2" rpy="0 0 0.3"/><axis xyz="0 0 1"/><limit lower="-2.5" upper="2.5" effort="1" velocity="1"/></joint>
  <joint name="j2" type="revolute"><parent link="l1"/><child link="l2"/>
    <origin xyz="0.05 0 0.1" rpy="0.4 -0.2 0"/><axis xyz="0 1 0"/><limit lower="-2" upper="2" effort="1" velocity="1"/></joint>
  <joint name="fixed_mount" type="fixed"><parent link="l2"/><child link="mount"/>
    <origin xyz="0.3 0.02 0" rpy="0 0.5 0"/></joint>
  <joint name="j3" type="continuous"><parent link="mount"/><child link="l3"/>
    <origin xyz="0 0 0.05" rpy="0 0 0"/><axis xyz="0.6 0 0.8"/></joint>
  <joint name="j4" type="revolute"><parent link="l3"/><child link="tip"/>
    <origin xyz="0.25 0 0" rpy="0 0 -0.7"/><axis xyz="1 0 0"/><limit lower="-3" upper="3" effort="1" velocity="1"/></joint>
</robot>
"""


def _pose(dh, q):
    return dh_frames(dh, q, np.eye(4))[-1]


def test_urdf_chain_matches_yourdfpy(tmp_path):
    path = tmp_path / "odd.urdf"
    path.write_text(URDF)
    chain = Chain.from_urdf(str(path), "base", "tip")
    assert chain.joint_names == ("j1", "j2", "j3", "j4")
    np.testing.assert_allclose(chain.lower, [-2.5, -2, -np.pi, -3])
    robot = yourdfpy.URDF.load(str(path))
    for q in np.random.default_rng(0).uniform(-2, 2, (20, 4)):
        robot.update_cfg(dict(zip(chain.joint_names, q)))
        np.testing.assert_allclose(chain.fk(q), robot.get_transform("tip", "base"), atol=1e-12)
    assert Chain.from_urdf(URDF, "base", "tip").n == 4  # XML text works too
    with pytest.raises(ValueError, match="no joint chain"):
        Chain.from_urdf(URDF, "l2", "nowhere")


def test_dh_chain_matches_independent_fk_and_jacobian():
    chain = Chain.from_dh(DH6)
    Q = np.random.default_rng(1).uniform(-np.pi, np.pi, (10, 6))
    Ts, Js = chain.fk_jacobian(Q)
    for q, T, J in zip(Q, Ts, Js):
        np.testing.assert_allclose(T, _pose(DH6, q), atol=1e-12)
        h = 1e-6  # central differences of the position rows
        for j in range(6):
            dq = np.zeros(6)
            dq[j] = h
            dp = (_pose(DH6, q + dq)[:3, 3] - _pose(DH6, q - dq)[:3, 3]) / (2 * h)
            np.testing.assert_allclose(J[:3, j], dp, atol=1e-7)


def _rot_err(Ra, Rb):
    return np.arccos(np.clip((np.trace(Ra.T @ Rb) - 1) / 2, -1, 1))


def test_full_pose_6dof_random_reachable_targets():
    chain = Chain.from_dh(DH6)
    rng = np.random.default_rng(2)
    solved = 0
    for q_true in rng.uniform(-np.pi, np.pi, (40, 6)):
        T = _pose(DH6, q_true)
        res = solve_ik(chain, T[:3, 3], T[:3, :3], rng=rng, time_budget_s=0.2)
        if res.success:
            solved += 1
            Ts = _pose(DH6, res.q)  # independent FK of the answer
            assert np.linalg.norm(Ts[:3, 3] - T[:3, 3]) <= 1e-5
            assert _rot_err(Ts[:3, :3], T[:3, :3]) <= 1e-4
            assert np.all(res.q >= chain.lower) and np.all(res.q <= chain.upper)
    assert solved >= 38


def test_position_only_paper_tsl2_and_joint_limits():
    # Table 2's joint values for TSL 2 are 3 cm off (0.3, 0, 0.3); IK, seeded there, fixes it
    lim = np.array([[1.5, 3.0], [2.0, 3.1], [1.5, 2.5]])
    chain = Chain.from_dh(TABLE2_DH, lim)
    seed = np.array([2.336, 2.8469, 2.0784])
    assert np.linalg.norm(_pose(TABLE2_DH, seed)[:3, 3] - [0.3, 0, 0.3]) > 0.03
    res = solve_ik(chain, np.array([0.3, 0.0, 0.3]), seed_q=seed, position_tolerance=1e-6)
    assert res.success and res.status == 0, res.message
    assert np.linalg.norm(_pose(TABLE2_DH, res.q)[:3, 3] - [0.3, 0, 0.3]) <= 1e-6
    assert np.all(res.q >= lim[:, 0]) and np.all(res.q <= lim[:, 1])


@pytest.mark.parametrize("strategy", ["dls", "sqp"])
def test_each_strategy_alone_solves(strategy):
    chain = Chain.from_dh(TABLE2_DH)
    target = _pose(TABLE2_DH, np.array([0.3, -1.0, 0.7]))[:3, 3]
    res = solve_ik(chain, target, strategies=[strategy], rng=np.random.default_rng(0))
    assert res.success and res.strategy == strategy


def test_unreachable_target_is_a_status_within_budget():
    chain = Chain.from_dh(TABLE2_DH)
    t0 = time.perf_counter()
    res = solve_ik(chain, np.array([2.0, 0.0, 0.0]), time_budget_s=0.05)
    assert time.perf_counter() - t0 < 0.05 + 0.1
    assert not res.success and res.status == 1
    assert "budget" in res.message and res.position_error > 1.0
    res = solve_ik(chain, np.array([2.0, 0.0, 0.0]), max_attempts=3, time_budget_s=30.0)
    assert not res.success and res.status == 2 and res.attempts == 3


def test_bad_input_names_the_field():
    chain = Chain.from_dh(TABLE2_DH)
    with pytest.raises(ValueError, match="position"):
        solve_ik(chain, np.zeros(2))
    with pytest.raises(ValueError, match="rotation"):
        solve_ik(chain, np.zeros(3), np.eye(2))
    with pytest.raises(ValueError, match="seed_q"):
        solve_ik(chain, np.zeros(3), seed_q=np.zeros(2))
    with pytest.raises(ValueError, match="strategies"):
        solve_ik(chain, np.zeros(3), strategies=["newton"])
    with pytest.raises(ValueError, match="limits"):
        Chain.from_dh(TABLE2_DH, np.zeros((2, 2)))


def test_tracik_urdf_is_the_chain(tmp_path):
    """The URDF handed to TRAC-IK has the chain's FK (yourdfpy) and limits (continuous
    where the range is a whole turn)."""
    lim = np.tile([-np.pi, np.pi], (6, 1))
    lim[1], lim[4] = [-2.0, 1.5], [-1.0, 2.5]
    chain = Chain.from_dh(DH6, lim)
    path = tmp_path / "chain.urdf"
    path.write_text(tracik_urdf(chain))
    robot = yourdfpy.URDF.load(str(path))
    kinds = [robot.joint_map[f"j{i + 1}"].type for i in range(6)]
    assert kinds == ["continuous", "revolute", "continuous", "continuous", "revolute", "continuous"]
    for q in np.random.default_rng(3).uniform(-2, 1.5, (20, 6)):
        robot.update_cfg({f"j{i + 1}": v for i, v in enumerate(q)})
        np.testing.assert_allclose(robot.get_transform("tip", "base"), chain.fk(q), atol=1e-12)


@pytest.mark.skipif(not tracik_available(), reason="pytracik not installed")
def test_full_pose_goes_to_tracik_within_limits_and_moved_base():
    """Full poses take TRAC-IK; answers are checked by an independent FK, within the
    limits (a bounded joint and full-turn joints wrapped into theirs), base pose applied."""
    lim = np.tile([-np.pi, np.pi], (6, 1))
    lim[1] = [-1.5, 1.5]
    base = np.eye(4)
    base[:3, 3] = [0.1, -0.2, 0.3]
    base[:3, :3] = _pose(np.array([[0.0, 0.7, 0.0]]), np.array([0.4]))[:3, :3]
    chain = Chain.from_dh(DH6, lim, base)
    rng = np.random.default_rng(5)
    solved = 0
    for q_true in rng.uniform(lim[:, 0], lim[:, 1], (40, 6)):
        T = dh_frames(DH6, q_true, base)[-1]
        res = solve_ik(chain, T[:3, 3], T[:3, :3], rng=rng, time_budget_s=0.05)
        assert res.strategy == "tracik"
        if res.success:
            solved += 1
            Ts = dh_frames(DH6, res.q, base)[-1]
            assert np.linalg.norm(Ts[:3, 3] - T[:3, 3]) <= 1e-5
            assert _rot_err(Ts[:3, :3], T[:3, :3]) <= 1e-4
            assert np.all(res.q >= chain.lower) and np.all(res.q <= chain.upper)
    assert solved >= 39
    res = solve_ik(chain, np.array([0.3, 0.1, 0.5]), rng=rng)  # position only: the own solvers
    assert res.strategy in ("dls", "sqp")
    with pytest.raises(ValueError, match="tracik"):
        solve_ik(chain, np.zeros(3), strategies=["tracik"])
