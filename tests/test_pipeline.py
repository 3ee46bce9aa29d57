"""The whole pipeline on a CoBRA task (meshes of a CNC machine): the DoF search reports
forward only, and the design it reports does the whole job, re-checked apart from the
engine from its files."""
import json

import pytest

from modsynth.engine.spec import TaskSpec
from tests.independent import assert_feasible
from tests.job_reference import recheck_job
from modsynth.engine.pipeline import STAGES, run_design


@pytest.fixture(scope="module")
def cobra3():
    raw = json.load(open("examples/cobra_PTP_3.json"))
    reports: list[tuple[str, float, str]] = []
    out = run_design(TaskSpec.model_validate(raw), progress=lambda *r: reports.append(r))
    out.reports = reports
    return raw, out


def test_cobra_ptp3_progress_never_goes_back(cobra3):
    """Stage and overall progress (what a polling client sees) only move forward."""
    overall = [STAGES.index(stage) + frac for stage, frac, _ in cobra3[1].reports]
    assert overall == sorted(overall) and overall[-1] == len(STAGES)
    assert any(msg.startswith("dof ") and ", design " in msg for stage, _, msg in cobra3[1].reports
               if stage == "search")


def test_cobra_ptp3_does_the_whole_job(cobra3, tmp_path):
    raw, out = cobra3
    r = out.result
    assert r["status"] == "succeeded", r["reason"]
    assert r["dof"] <= 5  # no more joints than before the whole-job search (5)
    assert all(c["ok"] for c in r["checks"].values()), r["checks"]
    first = r["buildable_search"][0]
    assert first["dof"] == min(s["dof"] for s in r["search"] if s["feasible"])  # from the continuous minimum up
    assert all(not s["feasible"] for s in r["buildable_search"][:-1]) and r["buildable_search"][-1]["feasible"]
    assert set(out.artifacts) == {"robot.urdf", "robot.srdf", "bom.json", "bom.csv", "paths.json"}
    recheck_job(raw, r, out.artifacts, tmp_path)


def test_cobra_ptp3_as_built_rechecked_independently(cobra3):
    raw, out = cobra3
    ab = out.result["as_built"]
    assert ab["feasible"]
    dh = [[row["a"], row["alpha"], row["d"]] for row in ab["dh"]]
    assert_feasible(raw, dh, out.result["planning"]["joint_values"])  # own FK, own FCL mesh, full-pose tolerances
    assert len(dh) == out.result["dof"] == len(out.result["modules"]["units"])
