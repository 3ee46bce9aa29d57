"""The same spec and seed give the same design end to end: result.json and every
artifact, wall-clock timings aside (the paper case through the whole pipeline)."""
import json

from tests.modules_helpers import paper_spec
from engine.pipeline import run_design

TIMINGS = {"seconds", "planning_seconds", "states_checked"}  # wall clock, and work done within a budget


def _strip(x):
    if isinstance(x, dict):
        return {k: _strip(v) for k, v in x.items() if k not in TIMINGS}
    if isinstance(x, list):
        return [_strip(v) for v in x]
    return x


def test_same_spec_and_seed_same_design_and_files():
    a, b = run_design(paper_spec()), run_design(paper_spec())
    assert a.result["status"] == "succeeded"
    assert _strip(a.result) == _strip(b.result)
    assert set(a.artifacts) == set(b.artifacts) == {"robot.urdf", "robot.srdf", "bom.json", "bom.csv", "paths.json"}
    for name in a.artifacts:
        if name.endswith(".json"):
            assert _strip(json.loads(a.artifacts[name])) == _strip(json.loads(b.artifacts[name])), name
        else:
            assert a.artifacts[name] == b.artifacts[name], name
    c = run_design(paper_spec(seed=1))  # the seed matters
    assert _strip(c.result) != _strip(a.result)
