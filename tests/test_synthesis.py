"""The design engine on the paper case, tasks made from known arms, and edge cases."""
import json
import time

import numpy as np
import pytest

from modsynth.engine.spec import TaskSpec
from tests.independent import assert_feasible
from tests.known_arm import known_arm_task
from modsynth.engine.synthesis.search import binary_search_order, synthesize
from modsynth.engine.task import prepare_task

PAPER = json.load(open("examples/paper_case.json"))


def test_binary_search_returns_smallest_feasible_and_starts_at_5():
    tried = []

    def feas(n):
        tried.append(n)
        return n >= 4

    assert binary_search_order([2, 3, 4, 5, 6, 7, 8], feas) == 4
    assert tried[0] == 5
    tried.clear()
    assert binary_search_order([2, 3, 4, 5, 6, 7, 8], lambda n: tried.append(n) or n >= 3) == 3
    assert binary_search_order([2, 3], lambda n: False) is None
    assert binary_search_order([6], lambda n: True) == 6


@pytest.fixture(scope="module")
def paper_result():
    return synthesize(prepare_task(TaskSpec.model_validate(PAPER))).to_dict()


def test_paper_case_succeeds_with_at_most_3_dof(paper_result):
    r = paper_result
    assert r["status"] == "succeeded", r["reason"]
    assert r["dof"] <= 3
    assert r["search"][0]["dof"] == 5
    assert len(r["dh"]) == r["dof"] and len(r["joint_values"]) == 3
    assert set(r["search"][0]) >= {"dof", "feasible", "objective", "seconds"}


def test_paper_case_rechecked_independently(paper_result):
    r = paper_result
    dh = [[row["a"], row["alpha"], row["d"]] for row in r["dh"]]
    c = assert_feasible(PAPER, dh, r["joint_values"])
    # the engine's reported clearances are the exact box clearances
    assert abs(c["min_obstacle"] - r["min_obstacle_clearance"]) < 1e-6
    if r["min_self_clearance"] is not None:
        assert abs(c["min_self"] - r["min_self_clearance"]) < 1e-6
    b = PAPER["bounds"]
    for row in r["dh"]:
        assert b["a"][0] <= row["a"] <= b["a"][1] and b["d"][0] <= row["d"] <= b["d"][1]
        assert b["alpha"][0] <= row["alpha"] <= b["alpha"][1]
    assert np.all(np.abs(r["joint_values"]) <= np.pi + 1e-12)


@pytest.mark.parametrize("n, N, seed", [(3, 3, 1), (3, 3, 2), (4, 5, 0)])
def test_known_arm_tasks_give_their_dof(n, N, seed):
    spec, dh_true, q_true = known_arm_task(n, N, seed)
    d = spec.model_dump()
    assert_feasible(d, dh_true, q_true)  # the generator's own arm does the task
    r = synthesize(prepare_task(spec)).to_dict()
    assert r["status"] == "succeeded", r["reason"]
    assert r["dof"] == n, r["search"]
    assert any(s["dof"] == n - 1 and not s["feasible"] for s in r["search"])
    assert_feasible(d, [[x["a"], x["alpha"], x["d"]] for x in r["dh"]], r["joint_values"])


def test_unreachable_task_is_infeasible_with_reason():
    d = {"task_locations": [{"position": [10.0, 0.0, 0.0]}], "seed": 3}
    t0 = time.monotonic()
    r = synthesize(prepare_task(TaskSpec.model_validate(d))).to_dict()
    assert time.monotonic() - t0 < 120
    assert r["status"] == "infeasible"
    assert "TSL 0 is 10.000 m from the base" in r["reason"]
    assert r["dof"] is None and r["search"]


def test_same_spec_and_seed_same_result():
    d = dict(PAPER, dof_candidates=[2, 3])
    a = synthesize(prepare_task(TaskSpec.model_validate(d))).to_dict()
    b = synthesize(prepare_task(TaskSpec.model_validate(d))).to_dict()
    for r in (a, b):
        r.pop("seconds")
        for s in r["search"]:
            s.pop("seconds")
    assert a == b


def test_slsqp_is_skipped_where_a_short_clearance_cannot_move(monkeypatch):
    """A link pair whose distance the held DH table alone sets: segment 0 on the base axis z0
    and the d-segment of joint 2 on z1, parallel to it 0.03 m away (a_1), closer than two
    capsule radii plus delta whatever the joint values.  Solver.fixable says so, and
    _run_start does not run SLSQP (phase B) on it; with a_1 free the same pair can move, and
    it does (phase A left as it came and the pose taken as met, so that phase B is reached)."""
    from modsynth.engine.synthesis import search, solver as sv
    from modsynth.engine.synthesis.objective import make_problem, pack
    from tests.modules_helpers import paper_spec

    task = prepare_task(paper_spec(obstacles=[]))
    dh = np.array([[0.03, 0.0, 0.3], [0.0, 0.0, 0.3]])  # (a, alpha, d) per joint
    prob = make_problem(task, 2)
    theta = np.zeros((prob.N, 2))
    x = pack(dh, theta)
    held = np.zeros(prob.nx, bool)
    held[6:] = True  # the joint values only
    only_theta = sv.Solver(prob, held, x)
    z = x[held]
    assert not only_theta.clear(z) and not only_theta.fixable(z)
    g, G = only_theta.ev.clearance(x)
    assert g.min() < 0 and np.abs(G[np.argmin(g)][held]).max() <= sv.FIXED_GRAD
    with_a1 = held.copy()
    with_a1[0] = True
    assert sv.Solver(prob, with_a1, x).fixable(x[with_a1])
    ran = []
    monkeypatch.setattr(sv.Solver, "phase_b", lambda self, z0, maxiter=80: ran.append(1) or z0)
    monkeypatch.setattr(sv.Solver, "pose_ok", lambda self, z: True)  # so that the clearance phases are reached
    monkeypatch.setattr(sv.Solver, "phase_a", lambda self, z0, hinge, max_nfev=60: z0)  # leave the pair short
    search._run_start(only_theta, 0, z, task)
    assert ran == []
    search._run_start(sv.Solver(prob, with_a1, x), 0, x[with_a1], task)
    assert ran == [1]
