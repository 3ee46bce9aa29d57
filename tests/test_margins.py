"""Margins beyond the limits (issue 25, item 4; engine/margins.py): a spec with
``margins.clearance_m`` gets a design whose clearance, re-checked independently
(tests/independent.py: own FK and FCL), is >= delta + margin; ``strict`` fails the check
instead; result.json reports what was achieved."""
from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest
from pydantic import ValidationError

from modsynth.engine.spec import TaskSpec
from tests.independent import check_design
from tests.service_harness import DESIGN_RUN_S

ROOT = Path(__file__).resolve().parent.parent
MARGIN = 0.003


def _spec() -> dict:
    """The paper case's last two TSLs among its ten cubes: its first 2-DoF design that does the
    job clears them by about 6 mm, less than delta (5 mm) + MARGIN; a later one clears 8.8 mm
    (in the Makefile's TEST_ENV; about 12 s)."""
    s = json.loads((ROOT / "examples" / "paper_case.json").read_text())
    s.update(name="margins", dof_candidates=[2, 3], task_locations=s["task_locations"][1:],
             margins={"clearance_m": MARGIN})
    return s


def modsynth(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "modsynth.worker.cli", *args], cwd=ROOT, capture_output=True, text=True,
                          timeout=DESIGN_RUN_S)


@pytest.fixture(scope="module")
def designed(tmp_path_factory) -> tuple[Path, dict, dict]:
    tmp = tmp_path_factory.mktemp("margins")
    (tmp / "spec.json").write_text(json.dumps(_spec()))
    r = modsynth("design", str(tmp / "spec.json"), "--out", str(tmp / "out"))
    assert r.returncode == 0, r.stderr[-3000:]
    return tmp / "out", json.loads((tmp / "out" / "result.json").read_text()), {"stderr": r.stderr}


def test_a_spec_with_margins_gets_a_design_with_that_clearance(designed) -> None:
    out, result, run = designed
    spec = _spec()
    delta = spec["safety_margin"]
    m = result["margins"]
    assert m["requested"] == {"clearance_m": MARGIN, "tolerance_fraction": 1.0, "strict": False}
    assert m["met"] is True and m["least_clearance_m"] >= delta + MARGIN and "missed" not in m, m
    c = check_design(spec, [[r["a"], r["alpha"], r["d"]] for r in result["as_built"]["dh"]],
                     result["planning"]["joint_values"])
    assert min(c["min_obstacle"], c["min_self"]) >= delta + MARGIN - 1e-6, c  # independently
    assert min(c["min_obstacle"], c["min_self"]) == pytest.approx(m["least_clearance_m"], abs=1e-6)
    assert m["clearance_m"] == pytest.approx(m["least_clearance_m"] - delta)
    tol = spec["position_tolerance"]
    assert m["tolerance_fraction"] == pytest.approx(max(c["position"]) / tol, abs=1e-9)
    designs = result["buildable_search"][0]["designs"]
    if designs[0]["checks_passed"] == 4 and len(designs) > 1:  # the search went on past it
        assert "does the job without the margins; searching on" in run["stderr"]


def test_strict_margins_fail_the_check_with_the_reason(designed, tmp_path: Path) -> None:
    """A re-map of the design (its own catalog) under strict margins it cannot have: the
    clearance check fails naming the margin, the revision is infeasible."""
    out, result, _ = designed
    spec = json.loads((out / "spec.json").read_text())
    spec["margins"] = {"clearance_m": 0.5, "tolerance_fraction": 1e-6, "strict": True}
    (tmp_path / "strict.json").write_text(json.dumps(spec))
    (tmp_path / "catalog.json").write_text("{}")
    r = modsynth("remap", str(out), "--spec", str(tmp_path / "strict.json"), "--catalog", str(tmp_path / "catalog.json"),
                 "--out", str(tmp_path / "remap"), "--quiet")
    assert r.returncode == 1, r.stderr
    rev = json.loads((tmp_path / "remap" / "result.json").read_text())
    assert rev["status"] == "infeasible"
    clearance, reach = rev["checks"]["clearance"], rev["checks"]["reach"]
    assert not clearance["ok"] and "margin: least clearance" in clearance["reason"] and "margins.strict" in \
        clearance["reason"], clearance
    assert not reach["ok"] and "margin: largest TSL error" in reach["reason"], reach
    assert rev["margins"]["met"] is False and len(rev["margins"]["missed"]) == 2


@pytest.mark.parametrize("margins, field", [({"clearance_m": -0.001}, "margins.clearance_m"),
                                            ({"tolerance_fraction": 0}, "margins.tolerance_fraction"),
                                            ({"tolerance_fraction": 1.5}, "margins.tolerance_fraction"),
                                            ({"clearance": 0.01}, "margins.clearance")])
def test_bad_margins_are_refused_naming_the_field(margins, field, tmp_path: Path) -> None:
    body = {"task_locations": [{"position": [0.3, 0, 0.3]}], "margins": margins}
    with pytest.raises(ValidationError) as e:
        TaskSpec.model_validate(body)
    assert field in {".".join(map(str, err["loc"])) for err in e.value.errors()}
    (tmp_path / "s.json").write_text(json.dumps(body))
    r = modsynth("design", str(tmp_path / "s.json"), "--out", str(tmp_path / "o"))
    assert r.returncode == 2 and field in r.stderr
