"""The check queue of a DoF's search (engine/check_queue.py) takes a check that ended
between a design source's steps (CheckQueue.poll, from the source's progress reports),
without waiting for the source's next design: a design found early in the twist tuples
was otherwise accepted only when the 12288 tuples had all been fitted."""
from __future__ import annotations

import time

from modsynth.engine.check_queue import CheckQueue, Settled
from modsynth.engine.design_search import DofOutcome, check_design
from modsynth.engine.parallel import executor_for
from modsynth.engine.synthesis.search import synthesize
from modsynth.engine.task import prepare_task
from tests.modules_helpers import paper_spec


def _queue(task, syn, ex, out):
    return CheckQueue(task, syn["dof"], time.monotonic() + 120, lambda f, m: None, out, ex, check_design)


def test_poll_takes_a_check_that_ended_on_a_worker():
    """One design of the paper case checked on a real 2-process pool: only poll() runs
    after its submit (no other submit, no drain), and it takes the check; it raises
    Settled exactly when that check settles the DoF."""
    task = prepare_task(paper_spec())
    syn = synthesize(task).to_dict()  # the continuous binary search's design at 2 joints
    out = DofOutcome(syn["dof"], [])
    settled, polls = False, 0
    with executor_for({"task": task}, 2) as ex:
        q = _queue(task, syn, ex, out)
        assert q.submit(syn, "multi-start", 0, 0.5) is False and len(q.pending) == 1  # running, not taken
        t_end = time.monotonic() + 120
        while q.pending and time.monotonic() < t_end:
            polls += 1
            try:
                q.poll()
            except Settled:
                settled = True
            time.sleep(0.02)
    assert not q.pending and len(out.candidates) == 1, "poll did not take the ended check"
    assert polls > 1  # it returned at once while the check ran
    assert settled == out.settled
    # the same design checked inline: the same verdict (the pool changes when, not what)
    inline_out = DofOutcome(syn["dof"], [])
    with executor_for({"task": task}, 1) as ex:
        q1 = _queue(task, syn, ex, inline_out)
        q1.submit(syn, "multi-start", 0, 0.5)
        q1.poll()  # inline: the check was taken at its submit, nothing to do
    assert [c.ok for c in inline_out.candidates] == [c.ok for c in out.candidates]
    assert inline_out.candidates[0].result["as_built"]["dh"] == out.candidates[0].result["as_built"]["dh"]
