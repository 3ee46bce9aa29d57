"""The whole pipeline on a CoBRA task: the minimal continuous design cannot be built
from the catalog, so larger DoFs are searched until the as-built arm does the task."""
import json

import pytest

from service.spec import TaskSpec
from tests.independent import assert_feasible
from worker.pipeline import STAGES, run_design


@pytest.fixture(scope="module")
def cobra3():
    raw = json.load(open("examples/cobra_PTP_3.json"))
    reports: list[tuple[str, float, str]] = []
    out = run_design(TaskSpec.model_validate(raw), progress=lambda *r: reports.append(r))
    out.reports = reports
    return raw, out


def test_cobra_ptp3_progress_never_goes_back(cobra3):
    """The buildable search reports inside "modules": stage and overall progress
    (what a polling client sees) only move forward."""
    overall = [STAGES.index(stage) + frac for stage, frac, _ in cobra3[1].reports]
    assert overall == sorted(overall) and overall[-1] == len(STAGES)
    assert any(msg.startswith("buildable search, dof ") for stage, _, msg in cobra3[1].reports if stage == "modules")


def test_cobra_ptp3_searches_for_a_buildable_dof(cobra3):
    raw, out = cobra3
    r = out.result
    assert r["status"] == "succeeded", r["reason"]
    tried = r["buildable_search"]
    first = tried[0]
    assert first["synthesis_feasible"] and not first["as_built_feasible"]
    assert r["dof"] > first["dof"]
    assert all(not t["as_built_feasible"] for t in tried if t["dof"] < r["dof"])
    assert any(t["dof"] == r["dof"] and t["as_built_feasible"] for t in tried)
    assert set(out.artifacts) == {"robot.urdf", "robot.srdf", "bom.json", "bom.csv", "paths.json"}


def test_cobra_ptp3_as_built_rechecked_independently(cobra3):
    raw, out = cobra3
    ab = out.result["as_built"]
    assert ab["feasible"]
    dh = [[row["a"], row["alpha"], row["d"]] for row in ab["dh"]]
    assert_feasible(raw, dh, ab["joint_values"])  # own FK, own FCL mesh, full-pose tolerances
    assert len(dh) == out.result["dof"] == len(out.result["modules"]["units"])
