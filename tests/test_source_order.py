"""The order of the design sources per DoF (engine.design_search.search_dof, engine.pipeline._ladder):
the grid pull's first starts before the multi-start until, at some DoF, they ran and gave
no design; then the next DoFs run the multi-start first."""
from __future__ import annotations

import time

from modsynth.engine import pipeline
from modsynth.engine.design_search import DofOutcome, search_dof
from modsynth.engine.parallel import executor_for
from modsynth.engine.task import prepare_task
from tests.modules_helpers import paper_spec


def test_search_dof_runs_the_grid_pull_first_or_after_the_multi_start():
    task = prepare_task(paper_spec())
    with executor_for({"task": task}, 1) as ex:  # inline, on the task as the pipeline gives it
        first = search_dof(task, 2, time.monotonic() + 120, lambda f, m: None, ex)
        after = search_dof(task, 2, time.monotonic() + 120, lambda f, m: None, ex, grid_first=False)
    assert first.feasible and after.feasible  # the paper case: its multi-start's 3rd design
    assert first.sources == ["twist_tuples", "grid_pull", "multi_start"]
    assert after.sources == ["twist_tuples", "multi_start"]
    # the same designs are checked either way here: the grid pull yielded none
    assert [c.result["as_built"]["dh"] for c in first.candidates] == [c.result["as_built"]["dh"] for c in after.candidates]


def test_the_ladder_moves_the_grid_pull_after_a_dof_where_it_yielded_nothing(monkeypatch):
    calls = []

    def fake(task, n, deadline, progress, executor, out, grid_first=True, runs=None):
        calls.append((n, grid_first))
        out.sources = ["twist_tuples", "grid_pull", "multi_start"] if grid_first else ["twist_tuples", "multi_start"]
        return out  # no design: the ladder goes on

    monkeypatch.setattr(pipeline, "search_dof", fake)
    pipeline._ladder(None, [3, 4, 5], time.monotonic() + 60, lambda f, m: None, None, {})
    assert calls == [(3, True), (4, False), (5, False)]
    calls.clear()

    class Pulled:  # a grid-pull design was checked at the first DoF: the order stays
        source, ok, margins_ok = "grid pull", False, True

    def fake_yield(task, n, deadline, progress, executor, out, grid_first=True, runs=None):
        fake(task, n, deadline, progress, executor, out, grid_first)
        out.candidates.append(Pulled())
        return out

    monkeypatch.setattr(pipeline, "search_dof", fake_yield)
    pipeline._ladder(None, [3, 4], time.monotonic() + 60, lambda f, m: None, None, {})
    assert calls == [(3, True), (4, True)]
    assert DofOutcome(3, []).sources == []
