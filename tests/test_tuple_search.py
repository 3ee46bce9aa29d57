"""The twist-tuple search (engine.modules.tuple_search): its kinematics against an
independent DH chain (tests/known_arm.py), and its designs for a witness task checked
by that chain and the spec's own tolerances (tests/job_reference.py), on the catalog grid."""
from __future__ import annotations

import time

import numpy as np
import pytest

from modsynth.engine.modules import orientation_curves as cv
from modsynth.engine.modules import projection as vc
from modsynth.engine.modules.mapping import map_dh
from modsynth.engine.modules.tuple_search import twist_tuples, tuple_designs
from modsynth.engine.spec import TaskSpec
from modsynth.engine.task import prepare_task
from tests.job_reference import tsl_misses
from tests.known_arm import chain
from tests.witness import witness_task


def test_tool_position_is_linear_in_the_lengths_and_orientation_needs_the_angles_only() -> None:
    rng = np.random.default_rng(3)
    B, N, n = 4, 3, 4
    alpha = rng.uniform(-1.5, 1.5, (B, n))
    afree = rng.random((B, n)) < 0.7
    theta = rng.uniform(-3, 3, (B, N, n))
    L = rng.uniform(0.0, 0.4, (B, 2 * n))
    A = vc.axes_matrix(alpha, theta, np.eye(3), afree)  # (B, N, 3, 2n)
    R = vc.rotations(alpha, theta, np.eye(3))[:, :, -1]
    for b in range(B):
        dh = np.c_[L[b, :n] * afree[b], alpha[b], L[b, n:]]
        for j in range(N):
            F = chain(dh, theta[b, j])[-1]
            np.testing.assert_allclose(A[b, j] @ L[b], F[:3, 3], atol=1e-12)
            np.testing.assert_allclose(R[b, j], F[:3, :3], atol=1e-12)


@pytest.mark.parametrize("n", [3, 4])
def test_orientation_curves_meet_every_orientation_exactly(n: int) -> None:
    rng = np.random.default_rng(n)
    alpha = rng.uniform(-1.5, 1.5, (1, n))
    truth = rng.uniform(-3, 3, (3, n))
    dh = np.c_[np.zeros(n), alpha[0], np.zeros(n)]
    Mrel = np.array([chain(dh, q)[-1][:3, :3] for q in truth])  # base at the origin
    f = cv.free_joint(alpha) if n == 4 else np.zeros(1, int)
    th, slack = cv.curve_thetas(alpha, np.maximum(f, 0), Mrel, np.linspace(-np.pi, np.pi, 12, endpoint=False))
    for j in range(len(truth)):
        ok = np.where(slack[0, j] >= 0)[0]
        assert ok.size, "a reachable orientation has no solution on its curve"
        for k in ok:
            np.testing.assert_allclose(chain(dh, th[0, j, k])[-1][:3, :3], Mrel[j], atol=1e-9)


def test_twist_tuples_are_on_the_catalog_grid() -> None:
    spec, _, _ = witness_task(3, 3, 1)
    task = prepare_task(spec)
    alpha, afree = twist_tuples(task, 3)
    tu = task.catalog.twist_unit
    deg = np.degrees(alpha)
    assert np.allclose(deg[afree] / tu.port_step_deg, np.round(deg[afree] / tu.port_step_deg))  # ports
    assert np.allclose(deg / tu.slot_step_deg, np.round(deg / tu.slot_step_deg))  # slot (a = 0) settings
    assert len({(tuple(a), tuple(f)) for a, f in zip(alpha, afree)}) == len(alpha)


@pytest.mark.parametrize("n,N,seed", [(4, 4, 8), (4, 5, 4)])
def test_a_witness_task_gets_a_catalog_design_that_meets_every_pose(n: int, N: int, seed: int) -> None:
    """Seeds on which snapping continuous designs found no buildable 4-DoF arm."""
    spec, _, _ = witness_task(n, N, seed)
    task = prepare_task(spec)
    dh, theta, ev = next(tuple_designs(task, n, time.monotonic() + 120))
    assert ev["feasible"]
    np.testing.assert_array_equal(map_dh(dh, task.catalog, spec.bounds).dh, dh)  # on the grid as it is
    raw = spec.model_dump(mode="json")
    for tsl, q in zip(raw["task_locations"], theta):
        F = chain(dh, q)[-1]  # the witness spec's base is the origin
        assert not tsl_misses(raw, tsl, F[:3, 3], F[:3, :3])


def test_the_float32_residuals_find_an_exact_witness_at_tight_tolerances() -> None:
    """The fit's residual planes are float32 (tuple_search.RESIDUAL_DTYPE): at 10 um / 1e-5 rad
    the witness task, built from a catalog arm, still gets a design, checked in float64 by the
    independent chain against those tolerances."""
    spec, _, _ = witness_task(3, 3, 2)
    raw = spec.model_dump(mode="json")
    raw.update(position_tolerance=1e-5, orientation_tolerance=1e-5)
    for tsl in raw["task_locations"]:
        tsl.pop("position_tolerance", None)
        tsl.pop("orientation_tolerance", None)
    tight = TaskSpec.model_validate(raw)
    dh, theta, ev = next(tuple_designs(prepare_task(tight), 3, time.monotonic() + 120))
    assert ev["feasible"]
    for tsl, q in zip(tight.model_dump(mode="json")["task_locations"], theta):
        F = chain(dh, q)[-1]
        assert not tsl_misses(raw, tsl, F[:3, 3], F[:3, :3])
