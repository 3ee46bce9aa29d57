"""bom.json / bom.csv of the Table 2 composition."""
import csv
import io
import json
import xml.etree.ElementTree as ET

import pytest

from modsynth.engine.modules.catalog import load_catalog
from modsynth.engine.composition import compose

from tests.modules_helpers import paper_spec, table2_synthesis
from modsynth.engine.task import prepare_task


@pytest.fixture(scope="module")
def docs():
    spec = paper_spec(payload_kg=0.0)
    fields, files = compose(prepare_task(spec), table2_synthesis())
    return spec, fields, json.loads(files["bom.json"]), files["bom.csv"], files["robot.urdf"]


def test_parts_quantities_and_masses(docs):
    _, fields, bom, _, urdf = docs
    cat = load_catalog()
    assert fields["modules"]["selected"] == "LLL" and bom["units"] == ["L1", "L4", "L4"]
    rows = {r["part"]: r for r in bom["parts"]}
    # three KA-58 joints, each with input and output casings and a twist unit; row 1's slot
    # twist and row 2's port twist are set on joints 2 and 3 (the last row has no twist)
    assert rows["KA-58 actuator"]["quantity"] == 3 and rows["KA-58 actuator"]["unit_mass_kg"] == 0.357
    assert rows["KA-58 actuator"]["mass_assumed"] is False
    for part in ("L input casing", "L output casing", "L twist unit"):
        assert rows[part]["quantity"] == 3 and rows[part]["mass_assumed"] is True
    assert rows["L parallel link module 0.250 m"]["quantity"] == 1
    perp = rows["L perpendicular link module 0.300 m"]
    assert perp["quantity"] == 2 and perp["used_at"] == ["joint 2", "joint 3"]
    link = cat.links.perpendicular
    assert perp["unit_mass_kg"] == pytest.approx(link.flange_pair_kg["L"].value + 0.3 * link.kg_per_m["L"].value)
    assert rows["tool flange"]["quantity"] == 1
    for r in bom["parts"]:
        assert r["total_mass_kg"] == pytest.approx(r["quantity"] * r["unit_mass_kg"])
    urdf_mass = sum(float(m.get("value")) for m in ET.fromstring(urdf).iter("mass"))
    assert bom["total_mass_kg"] == pytest.approx(urdf_mass) == pytest.approx(fields["modules"]["combinations"][0]["mass_kg"])


def test_csv_matches_json(docs):
    _, _, bom, text, _ = docs
    rows = list(csv.DictReader(io.StringIO(text)))
    assert [r["part"] for r in rows] == [r["part"] for r in bom["parts"]]
    for c, j in zip(rows, bom["parts"]):
        assert int(c["quantity"]) == j["quantity"]
        assert float(c["total_mass_kg"]) == pytest.approx(j["total_mass_kg"])
        assert c["used_at"] == "; ".join(j["used_at"])


def test_assembly_notes(docs):
    _, fields, bom, _, _ = docs
    notes = bom["assembly"]
    assert [n["unit"] for n in notes] == ["L1", "L4", "L4", "tool"]
    assert notes[0]["input_port"] == "Ip1" and notes[0]["twist"] is None
    t1, t2 = notes[1]["twist"], notes[2]["twist"]
    assert (t1["method"], t1["angle_deg"], t1["port"], t1["slot_index"]) == ("slot", 60.0, "Ip2", -3)
    assert (t2["method"], t2["angle_deg"], t2["hole_index"]) == ("port", 60.0, 2)
    assert "slot to index -3" in notes[1]["mounting"] and "hole 2 of 12" in notes[2]["mounting"]
    assert notes[0]["output_links"] == ["parallel link 0.250 m"]
    assert notes[3]["twist"]["method"] == "none"
    assert fields["as_built"]["twists"] == [n["twist"] for n in notes[1:]]


def test_no_feasible_sequence_says_so_and_still_exports_the_least_loaded():
    spec = paper_spec(payload_kg=40.0)
    fields, files = compose(prepare_task(spec), table2_synthesis())
    mods = fields["modules"]
    assert mods["selected"] is None and not any(c["feasible"] for c in mods["combinations"])
    assert "no H/L sequence keeps every joint within its nominal torque" in mods["reason"]
    least = min(mods["combinations"], key=lambda c: c["peak_torque_ratio"])
    assert mods["exported"] == least["variants"] and json.loads(files["bom.json"])["variants"] == least["variants"]
    assert float(ET.fromstring(files["robot.urdf"]).find("link[@name='payload']/inertial/mass").get("value")) == 40.0
