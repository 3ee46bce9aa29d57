"""The first-order rounding model (engine/modules/linear_rounding.py) ranks catalog tables.

Reference: a witness arm (tests/witness.py) whose DH table is on the catalog grid and
whose tool poses are the task.  A continuous design a little off the witness (its table
perturbed by about 1 cm / 2 deg, the pose re-solved so it meets the task again) must rank
the witness's own table first, and that table re-solved from the predicted joint values
must meet the task as the exact check sees it.  The prediction itself is checked against
the exact re-solve (every DH entry held) of tables one grid step off the witness.
"""
from __future__ import annotations

import numpy as np

from tests.perturbed import perturbed_designs
from tests.witness import FAMILIES, witness_task
from modsynth.engine.task import prepare_task
from modsynth.engine.modules.linear_rounding import linear_candidates
from modsynth.engine.modules.mapping import map_dh
from modsynth.engine.synthesis.objective import Evaluator, make_problem, pack
from modsynth.engine.synthesis.search import evaluate_design, refine_design


def _witness():
    n, N, position_only, boxes = FAMILIES["4dof_4poses"]
    spec, dh, q = witness_task(n, N, 0, position_only, boxes)
    return prepare_task(spec), dh, q


def _worst(task, dh: np.ndarray, theta: np.ndarray) -> float:
    """The worst normalized TSL error (1 on the tolerance's edge) of a design."""
    ep, eo = Evaluator(make_problem(task, dh.shape[0])).normalized_errors(pack(dh, theta))
    return float(max(ep.max(), eo.max()))


def test_a_perturbed_witness_ranks_its_own_table_first():
    task, dh, q = _witness()
    spec, cat = task.spec, task.catalog
    n, N = dh.shape[0], q.shape[0]
    assert np.allclose(map_dh(dh, cat, spec.bounds).dh, dh)  # the reference is on the grid
    first = 0
    for d1, th1 in perturbed_designs(task, dh, q, 5, 1, 0.008, 0.03):
        cands = linear_candidates(task, d1, th1, top=6)
        scores = [s for _, _, s in cands]
        assert scores == sorted(scores) and len(cands) == 6
        for table, th, _ in cands:  # every table is buildable as it is
            np.testing.assert_allclose(map_dh(table, cat, spec.bounds).dh, table, atol=1e-12)
            assert th.shape == (N, n)
        if np.allclose(cands[0][0], dh):
            first += 1
            assert cands[0][2] < 1.0  # predicted within tolerance
            ev = refine_design(task.with_starts(1), dh, cands[0][1], np.ones(dh.shape, bool))
            assert evaluate_design(task, dh, np.asarray(ev["joint_values"]))["feasible"]
    assert first >= 4, f"the witness table ranked first for {first} of 5 perturbations"


def test_the_prediction_follows_the_exact_resolve_for_one_grid_step():
    """Each non-zero length of the witness moved by one 25 mm step with the twists held:
    the predicted worst error against the exact re-solve's (first order: the same to
    within a fifth of the larger, or 0.1 of the tolerance)."""
    task, dh, q = _witness()
    fixed = np.ones(dh.shape, bool)
    step = task.catalog.links.step("parallel")
    checked = 0
    for i, c in zip(*np.nonzero(dh[:, [0, 2]] > 0)):
        col = 2 * c
        moved = dh.copy()
        moved[i, col] += step
        fx = np.ones(dh.shape, bool)
        fx[i, col] = False  # the one length that may take another grid value
        cands = linear_candidates(task, moved, q, top=64, fixed=fx)
        mine = [(t, th, s) for t, th, s in cands if np.allclose(t, moved)]
        assert len(mine) == 1
        _, th, predicted = mine[0]
        ev = refine_design(task.with_starts(1), moved, th, fixed)
        exact = _worst(task, moved, np.asarray(ev["joint_values"]))
        assert abs(predicted - exact) <= max(0.2 * max(predicted, exact), 0.1), (i, col, predicted, exact)
        checked += 1
    assert checked >= 3
