"""A job's overall progress: stage shares (worker/kinds.py) and the buildable search's
split over the DoF ladder (engine/pipeline.py ladder_span); bench/eta.py's reading."""
import pytest

from bench.eta import eta_at, read_progress
from modsynth.engine.pipeline import LADDER_FIRST, STAGE_SHARES, ladder_span
from modsynth.worker.kinds import overall


@pytest.mark.parametrize("count", [1, 2, 3, 6])
def test_the_ladder_spans_tile_the_buildable_search(count):
    spans = [ladder_span(i, count) for i in range(count)]
    assert spans[0][0] == 0.0 and spans[-1][1] == 1.0
    assert all(a[1] == pytest.approx(b[0]) for a, b in zip(spans, spans[1:]))  # no gap, no overlap
    if count > 1:
        assert spans[0][1] == pytest.approx(LADDER_FIRST)  # the first DoF tried: most of it


def test_overall_progress_by_stage_share():
    assert sum(STAGE_SHARES) == pytest.approx(1.0)
    assert overall("design", "search", 0.0) == 0.0
    assert overall("design", "search", 1.0) == pytest.approx(STAGE_SHARES[0])
    assert overall("design", "planning", 1.0) == pytest.approx(1.0)
    assert overall("planning", "planning", 0.5) == pytest.approx(0.75)  # equal shares where none given
    assert overall("mapping", "urdf", 2.0) == pytest.approx(2 / 3)  # a fraction past 1 is the stage's end


def test_eta_at_a_fifth_of_the_job_against_the_time_left():
    lines = [(1.0, "[search      0.0%] start"), (2.0, "warning: x"), (3.0, "[search     21.1%] dof 3"),
             (9.0, "[search    100.0%] search done"), (9.0, "[planning  100.0%] succeeded"),
             (9.5, "[views       0.0%] writing viewer.html and plots/")]
    progress, other = read_progress(lines)
    assert other == ["warning: x"] and [p[1] for p in progress] == ["search"] * 3 + ["planning", "views"]
    e = eta_at(progress)
    p = overall("design", "search", 0.211)
    # from the job's first report (t = 1) to its last (t = 9): 2 s done, 6 s left
    assert e["t"] == 2.0 and e["left_s"] == 6.0 and e["eta_s"] == pytest.approx(2.0 * (1 - p) / p, abs=0.05)
