"""The pull to the grid (engine/modules/grid_pull.py) finds a buildable arm near a continuous one.

Reference: a witness arm (tests/witness.py) whose DH table is on the catalog grid and
whose tool poses are the task.  A continuous design a little off the witness (its
table perturbed by about 1 cm / 3 deg, the pose re-solved so it meets the task again) is
pulled to the grid: snapped, it must be the witness's own table, and its joint values
re-solved must meet the task exactly as checked.
"""
from __future__ import annotations

import numpy as np

from tests.perturbed import perturbed_designs
from tests.witness import FAMILIES, witness_task
from modsynth.engine.task import prepare_task
from modsynth.engine.modules.grid_pull import pull_to_grid
from modsynth.engine.modules.mapping import map_dh
from modsynth.engine.synthesis.search import evaluate_design, refine_design


def test_a_perturbed_witness_is_pulled_back_onto_its_own_grid_table():
    n, N, position_only, boxes = FAMILIES["4dof_4poses"]
    spec, dh, q = witness_task(n, N, 0, position_only, boxes)
    task = prepare_task(spec)
    cat = task.catalog
    assert np.allclose(map_dh(dh, cat, spec.bounds).dh, dh)  # the reference is on the grid
    recovered = 0
    for d1, th1 in perturbed_designs(task, dh, q, 5, 0, 0.01, 0.03):
        d2, th2 = pull_to_grid(task, d1, th1)
        table = map_dh(d2, cat, spec.bounds).dh
        if np.allclose(table, dh):
            recovered += 1
            ev = refine_design(task.with_starts(1), table, th2, np.ones(dh.shape, bool))
            assert evaluate_design(task, table, np.asarray(ev["joint_values"]))["feasible"]
    assert recovered >= 3, f"the witness table came back from {recovered} of 5 perturbations"
