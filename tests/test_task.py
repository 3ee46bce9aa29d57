"""One prepared task per design: the spec becomes an :class:`engine.task.Task` once, and
no stage rebuilds the scene (its FCL objects) or the targets and tolerances."""
from __future__ import annotations

import pickle
import sys
from pathlib import Path

import numpy as np
import pytest

from engine.export.viewer import write_design_views
from engine.pipeline import run_design
from engine.synthesis import collision
from engine import tolerance
from engine.task import prepare_task
from tests.modules_helpers import paper_spec
from worker.cli import load_spec

ROOT = Path(__file__).resolve().parent.parent


def _count_calls(monkeypatch: pytest.MonkeyPatch, module, name: str) -> list[int]:
    """Wrap ``module.name`` wherever a loaded module holds it; returns a one-item call counter."""
    original, calls = getattr(module, name), [0]

    def counted(*args, **kwargs):
        calls[0] += 1
        return original(*args, **kwargs)

    for mod in list(sys.modules.values()):
        if getattr(mod, name, None) is original:
            monkeypatch.setattr(mod, name, counted)
    return calls


def test_the_scene_and_the_targets_are_built_once_per_design(monkeypatch: pytest.MonkeyPatch,
                                                             tmp_path: Path) -> None:
    """The paper case through every stage (synthesis, as-built, export, planning, then the
    CLI's viewer and plots, as ``modsynth design`` runs them): one scene, one tolerance model."""
    scenes = _count_calls(monkeypatch, collision, "build_scene")
    tolerances = _count_calls(monkeypatch, tolerance, "tolerances_of")
    spec = load_spec(str(ROOT / "examples" / "paper_case.json"))
    task = prepare_task(spec)
    res = run_design(spec, task=task)
    assert res.result["status"] == "succeeded" and "paths.json" in res.artifacts  # every stage ran
    assert pickle.loads(pickle.dumps(res)).result == res.result  # a worker's attempt pipes it back
    write_design_views(tmp_path, spec, res.result, res.artifacts, task)
    assert (tmp_path / "viewer.html").exists()
    assert scenes[0] == 1, f"build_scene ran {scenes[0]} times for one design"
    assert tolerances[0] == 1, f"tolerances_of ran {tolerances[0]} times for one design"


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
