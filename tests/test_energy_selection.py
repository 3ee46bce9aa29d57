"""spec.selection = "energy": the H/L sequence with the least work against gravity along
the planned path is selected, and when that is not the sequence first planned for, the
arm is re-exported and re-planned for it (its module geometry and joint speeds differ)."""
import io
import json
import math

import numpy as np
import yourdfpy

from modsynth.engine.modules.catalog import load_catalog
from tests.modules_helpers import paper_spec, table2_synthesis
from tests.test_planning import check_paths
from modsynth.engine.design_search import export_and_plan
from modsynth.engine import composition, pipeline
from modsynth.engine.task import prepare_task


def _rad_s(units: str) -> list[float]:
    rpm = {k: a.no_load_speed_rpm for k, a in load_catalog(None).actuators.items()}
    return [rpm[u] * 2 * math.pi / 60 for u in units]


def test_paper_case_selected_by_energy_records_its_choice():
    out = pipeline.run_design(paper_spec(selection="energy"))
    mods = out.result["modules"]
    feasible = [c for c in mods["combinations"] if c["feasible"]]
    least = min(feasible, key=lambda c: (c["energy_j"], c["mass_kg"]))
    assert mods["selected"] == least["variants"] == mods["energy_selection"]["selected"]
    assert mods["ranking"] == composition.RANKING["energy"] and "least energy" in mods["reason"]
    assert set(mods["energy_selection"]["energies_j"]) == {c["variants"] for c in mods["combinations"]}
    np.testing.assert_allclose(out.result["planning"]["velocity_limits"], _rad_s(mods["selected"]))


def test_a_different_energy_choice_is_re_exported_and_re_planned():
    """Start as if the heaviest sequence had been chosen and planned: the energy
    selection must move to a lighter-working one and everything downstream follow it."""
    spec = paper_spec(selection="energy")
    syn = table2_synthesis()
    comp = composition.compose_modules(prepare_task(spec), syn)
    assert comp.as_built.feasible and "HHH" in [c.variants for c in comp.combinations if c.feasible]
    heavy = composition.reselect(prepare_task(spec), comp, "HHH", "test setup: HHH planned first")
    result = dict(syn)
    out = pipeline.DesignOutput(result=result)
    out.artifacts = export_and_plan(prepare_task(spec), result, heavy, lambda f, m: None, lambda f, m: None)
    first_energy = {c["variants"]: c["energy_j"] for c in result["modules"]["combinations"]}
    pipeline.select_by_energy(prepare_task(spec), result, heavy, out, lambda f, m: None)

    mods, sel = result["modules"], result["modules"]["energy_selection"]
    expect = min((c for c in mods["combinations"] if c["feasible"]),
                 key=lambda c: (first_energy[c["variants"]], c["mass_kg"]))["variants"]
    assert sel["first_planned_for"] == "HHH" and sel["energies_j"] == first_energy
    assert mods["selected"] == sel["selected"] == expect != "HHH" and sel["replanned"]
    assert first_energy[expect] < first_energy["HHH"]
    # downstream follows the new selection: speeds, URDF, BOM, and a clean re-planned path
    vmax = _rad_s(expect)
    np.testing.assert_allclose(result["planning"]["velocity_limits"], vmax)
    robot = yourdfpy.URDF.load(io.StringIO(out.artifacts["robot.urdf"]))
    limits = [j.limit.velocity for j in robot.robot.joints if j.type in ("revolute", "continuous")]
    np.testing.assert_allclose(limits, vmax)
    assert json.loads(out.artifacts["bom.json"])["units"] == mods["units"]
    assert [u[0] for u in mods["units"]] == list(expect)
    built = [[r["a"], r["alpha"], r["d"]] for r in result["as_built"]["dh"]]  # snapped twists
    check_paths(spec, built, np.array(result["planning"]["joint_values"]), vmax,
                json.loads(out.artifacts["paths.json"]))


def _heavy_first(spec):
    """The Table 2 arm planned with HHH selected (the test's starting point)."""
    syn = table2_synthesis()
    comp = composition.compose_modules(prepare_task(spec), syn)
    heavy = composition.reselect(prepare_task(spec), comp, "HHH", "test setup: HHH planned first")
    result = dict(syn)
    out = pipeline.DesignOutput(result=result)
    out.artifacts = export_and_plan(prepare_task(spec), result, heavy, lambda f, m: None, lambda f, m: None)
    assert result["planning"]["ok"]
    return heavy, result, out


def test_a_failed_re_plan_keeps_the_first_sequence():
    spec = paper_spec(selection="energy")
    heavy, result, out = _heavy_first(spec)
    before = (json.dumps(result["planning"]), out.artifacts["robot.urdf"], out.artifacts["paths.json"])
    # the re-plan gets no time at all: segment 1 -> 2 needs a detour, so it cannot plan
    starved = paper_spec(selection="energy", planning={"time_budget_s": 1e-4})
    pipeline.select_by_energy(prepare_task(starved), result, heavy, out, lambda f, m: None)
    sel = result["modules"]["energy_selection"]
    assert sel["replanned"] and sel["selected"] == "HHH" == result["modules"]["selected"]
    assert "re-plan failed" in sel["reason"] and sel["energies_j"]
    assert (json.dumps(result["planning"]), out.artifacts["robot.urdf"], out.artifacts["paths.json"]) == before


def test_no_energy_selection_on_an_incomplete_first_plan_or_without_feasible_sequences():
    spec = paper_spec(selection="energy")
    heavy, result, out = _heavy_first(spec)
    result["planning"]["ok"] = False  # as if a segment had failed
    pipeline.select_by_energy(prepare_task(spec), result, heavy, out, lambda f, m: None)
    sel = result["modules"]["energy_selection"]
    assert sel["selected"] == "HHH" and not sel["replanned"] and "incomplete" in sel["reason"]
    heavy = paper_spec(selection="energy", payload_kg=6.0)
    comp = composition.compose_modules(prepare_task(heavy), table2_synthesis())
    result = dict(table2_synthesis())
    out = pipeline.DesignOutput(result=result)
    out.artifacts = export_and_plan(prepare_task(heavy), result, comp, lambda f, m: None, lambda f, m: None)
    pipeline.select_by_energy(prepare_task(heavy), result, comp, out, lambda f, m: None)
    mods = result["modules"]
    assert not any(c["feasible"] for c in mods["combinations"]) and mods["selected"] is None
    assert not result["checks"]["torque"]["ok"]  # such a design never succeeds (the search moves on)
    assert mods["energy_selection"]["selected"] is None and "no torque-feasible" in mods["energy_selection"]["reason"]
