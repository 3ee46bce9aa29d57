"""The module catalog: paper Table 1 exactly, every other value flagged as assumed."""
import json

import pytest

from modsynth.engine.modules.catalog import default_catalog_dict, load_catalog

TABLE1 = {"H": ("KA-75+", 0.57, 12.2, 12.0, 30.5, 3), "L": ("KA-58", 0.357, 20.3, 3.6, 6.8, 3)}
# the only numbers the paper gives besides Table 1 (section 3)
PAPER_TWIST = {"slot_step_deg": 10.0, "slot_limit_deg": 90.0, "port_holes": 12, "port_step_deg": 30.0}


def test_table1_exact():
    cat = load_catalog()
    for v, (model, mass, rpm, nom, mx, eps) in TABLE1.items():
        a = cat.actuators[v]
        assert (a.model, a.mass_kg, a.no_load_speed_rpm, a.nominal_torque_nm, a.max_torque_nm, a.epsilon) == \
            (model, mass, rpm, nom, mx, eps)
    tu = cat.twist_unit
    assert {k: getattr(tu, k) for k in PAPER_TWIST} == PAPER_TWIST
    assert tu.ports == ["Ip1", "Ip2"]


def _numbers_outside_assumed(node, path, out):
    if isinstance(node, dict):
        if node.get("assumed") is True:
            assert "value" in node, path
            return
        for k, v in node.items():
            _numbers_outside_assumed(v, f"{path}.{k}", out)
    elif isinstance(node, list):
        for k, v in enumerate(node):
            _numbers_outside_assumed(v, f"{path}[{k}]", out)
    elif isinstance(node, (int, float)) and not isinstance(node, bool):
        out.append(path)


def test_every_non_paper_number_is_marked_assumed():
    raw = default_catalog_dict()
    unflagged = []
    _numbers_outside_assumed(raw, "", unflagged)
    paper = {f".actuators.{v}.{k}" for v in "HL" for k in
             ("mass_kg", "no_load_speed_rpm", "nominal_torque_nm", "max_torque_nm", "epsilon")}
    paper |= {f".twist_unit.{k}" for k in PAPER_TWIST}
    paper |= {f".casings.{v}.{k}" for v in "HL" for k in ("mounting_holes", "output_holes")}  # paper: 8 and 12
    assert set(unflagged) == paper
    assert raw["casings"]["H"]["mounting_holes"] == 8 and raw["casings"]["L"]["output_holes"] == 12
    cat = load_catalog()
    assert "links.parallel.lengths_m" in cat.assumptions()
    assert cat.links.perpendicular.lengths_m.value[0] == 0.025
    assert cat.links.perpendicular.lengths_m.value[-1] == 0.5


def test_custom_catalog_merges_over_default_and_validates():
    cat = load_catalog({"actuators": {"L": {"nominal_torque_nm": 1.0}}, "name": "weak light"})
    assert cat.actuators["L"].nominal_torque_nm == 1.0
    assert cat.actuators["L"].mass_kg == 0.357 and cat.actuators["H"].nominal_torque_nm == 12.0
    assert cat.name == "weak light"
    cat = load_catalog({"tool_flange": {"mass_kg": 0.2}})  # a plain number: not assumed
    assert cat.tool_flange.mass_kg.value == 0.2 and not cat.tool_flange.mass_kg.assumed
    with pytest.raises(ValueError, match=r"catalog\.actuators\.L\.mass_kg"):
        load_catalog({"actuators": {"L": {"mass_kg": -1}}})
    with pytest.raises(ValueError, match=r"catalog\.twist_unit"):
        load_catalog({"twist_unit": {"port_holes": 10}})
    with pytest.raises(ValueError, match=r"catalog\.links\.parallel\.lengths_m"):
        load_catalog({"links": {"parallel": {"lengths_m": [0.2, 0.1]}}})
    json.dumps(cat.model_dump())  # serializable
