"""One in-process run of the paper case through every stage, as ``modsynth design`` runs
them, checked two ways:

- the same spec and seed give the same design end to end: result.json and every artifact,
  wall-clock timings aside, equal those of the session's CLI run (another process, on a
  loaded machine: the suite runs beside it); this run checks its designs inline
  (``MODSYNTH_PROCESSES=1``), the CLI run on a pool of 2 worker processes;
- one prepared task per design: the spec becomes an :class:`engine.task.Task` once, and no
  stage rebuilds the scene (its FCL objects) or the targets and tolerances.
"""
from __future__ import annotations

import json
import pickle
import sys
from pathlib import Path
from types import SimpleNamespace

import pytest

from modsynth.engine import tolerance
from modsynth.engine.export.viewer import write_design_views
from modsynth.engine.pipeline import run_design
from modsynth.engine.synthesis import collision
from modsynth.engine.synthesis.search import synthesize
from modsynth.engine.task import prepare_task
from tests.modules_helpers import paper_spec
from modsynth.worker.cli import load_spec

ROOT = Path(__file__).resolve().parent.parent
TIMINGS = {"seconds", "planning_seconds", "states_checked", "stage_seconds", "worker_stage_seconds"}  # wall clock, and work done within a budget


def _strip(x):
    if isinstance(x, dict):
        return {k: _strip(v) for k, v in x.items() if k not in TIMINGS}
    if isinstance(x, list):
        return [_strip(v) for v in x]
    return x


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


@pytest.fixture(scope="module")
def counted_run(tmp_path_factory: pytest.TempPathFactory) -> SimpleNamespace:
    """The paper case in this process (pipeline, then the CLI's viewer and plots), counting
    the calls of ``build_scene`` and ``tolerances_of``."""
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("MODSYNTH_PROCESSES", "1")  # the CLI run has 2 (tests/conftest.py)
        scenes = _count_calls(mp, collision, "build_scene")
        tolerances = _count_calls(mp, tolerance, "tolerances_of")
        spec = load_spec(str(ROOT / "examples" / "paper_case.json"))
        task = prepare_task(spec)
        res = run_design(spec, task=task)
        views = tmp_path_factory.mktemp("views")
        write_design_views(views, spec, res.result, res.artifacts, task)
    return SimpleNamespace(res=res, scenes=scenes[0], tolerances=tolerances[0], views=views)


def test_the_scene_and_the_targets_are_built_once_per_design(counted_run: SimpleNamespace) -> None:
    res = counted_run.res
    assert res.result["status"] == "succeeded" and "paths.json" in res.artifacts  # every stage ran
    assert pickle.loads(pickle.dumps(res)).result == res.result  # a worker's attempt pipes it back
    assert (counted_run.views / "viewer.html").exists()
    assert counted_run.scenes == 1, f"build_scene ran {counted_run.scenes} times for one design"
    assert counted_run.tolerances == 1, f"tolerances_of ran {counted_run.tolerances} times for one design"


def test_same_spec_and_seed_same_design_and_files(counted_run: SimpleNamespace, paper_cli) -> None:
    a = counted_run.res
    assert a.result["status"] == "succeeded"
    assert _strip(a.result) == _strip(json.loads((paper_cli.out / "result.json").read_text()))
    assert set(a.artifacts) == {"robot.urdf", "robot.srdf", "bom.json", "bom.csv", "paths.json"}
    for name, text in a.artifacts.items():
        cli = (paper_cli.out / name).read_text()
        if name.endswith(".json"):
            assert _strip(json.loads(text)) == _strip(json.loads(cli)), name
        else:
            assert text == cli, name
    other = synthesize(prepare_task(paper_spec(seed=1))).to_dict()  # the seed matters
    assert _strip(other["search"]) != _strip(a.result["search"])
