"""The whole-job multi-start reuses the binary search's starts (engine.synthesis.search.solve_inner's
``runs``): the same designs in the same order, without running those starts again."""
from __future__ import annotations

import time

import numpy as np
from threadpoolctl import threadpool_limits

from modsynth.engine.synthesis import search
from modsynth.engine.task import prepare_task
from tests.modules_helpers import paper_spec


def _multi_start(task, runs, monkeypatch):
    """The designs a multi-start at dof 2 offers (start index, x) up to its 3rd, and the starts it ran."""
    ran, offered = [], []
    real = search._run_start
    monkeypatch.setattr(search, "_run_start", lambda solver, k, z0, t: ran.append(k) or real(solver, k, z0, t))

    def on_feasible(x, ev, k):
        offered.append((k, np.array(x)))
        return len(offered) >= 3 or False

    with threadpool_limits(limits=1):  # as in the pipeline and the probe (BLAS threads change the last bits)
        att = search.solve_inner(task, 2, time.monotonic() + 300, on_feasible=on_feasible, runs=runs)
    monkeypatch.setattr(search, "_run_start", real)
    return att, offered, ran


def test_the_multi_start_takes_the_probes_starts_instead_of_running_them(monkeypatch):
    task = prepare_task(paper_spec())
    runs: dict = {}
    syn = search.synthesize(task, runs=runs).to_dict()
    probe = next(s for s in syn["search"] if s["dof"] == 2)
    assert syn["dof"] == 2 and len(runs[2]) == probe["starts"] >= 1  # every start the probe ran is kept

    fresh, offered_fresh, ran_fresh = _multi_start(task, None, monkeypatch)
    known = len(runs[2])
    reused, offered_reused, ran_reused = _multi_start(task, runs[2], monkeypatch)
    assert [k for k, _ in offered_reused] == [k for k, _ in offered_fresh]
    for (_, a), (_, b) in zip(offered_reused, offered_fresh):
        np.testing.assert_array_equal(a, b)
    assert ran_fresh == list(range(fresh.starts))
    assert ran_reused == list(range(known, reused.starts))  # the probe's starts were not run again
    assert reused.starts == fresh.starts
    assert len(runs[2]) == reused.starts  # and the starts run now were added


def test_a_solve_from_a_given_design_neither_reads_nor_fills_the_runs():
    task = prepare_task(paper_spec())
    runs: dict = {}
    syn = search.synthesize(task, runs=runs).to_dict()
    before = len(runs[2])
    dh = np.array([[r["a"], r["alpha"], r["d"]] for r in syn["dh"]])
    x0 = np.concatenate([dh.T.ravel(), np.asarray(syn["joint_values"]).ravel()])
    att = search.solve_inner(task.with_starts(1), 2, time.monotonic() + 60, x_start=x0, runs=runs[2])
    assert att.starts == 1 and len(runs[2]) == before
