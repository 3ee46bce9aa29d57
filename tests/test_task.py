"""A prepared task holds the spec as arrays (that no stage rebuilds them is shown in
tests/test_determinism.py, on the paper case through every stage)."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from modsynth.engine.task import prepare_task
from tests.modules_helpers import paper_spec

ROOT = Path(__file__).resolve().parent.parent


def test_a_prepared_task_holds_the_spec_as_arrays() -> None:
    spec = paper_spec()
    task = prepare_task(spec)
    N = len(spec.task_locations)
    assert task.base.shape == (4, 4) and task.targets.position.shape == (N, 3)
    np.testing.assert_array_equal(task.bounds, [spec.bounds.a, spec.bounds.alpha, spec.bounds.d, spec.bounds.theta])
    assert len(task.scene.fcl_objects) == len(spec.obstacles)
    assert task.catalog.actuators.keys() == {"H", "L"}
    fewer = task.with_starts(1)
    assert fewer.spec.max_starts == 1 and fewer.scene is task.scene and fewer.targets is task.targets
    assert task.spec.max_starts == spec.max_starts
