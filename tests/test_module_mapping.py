"""DH -> units and twist snapping (paper sec. 4 rules)."""
import numpy as np
import pytest

from modsynth.engine.spec import Bounds
from modsynth.engine.modules.catalog import load_catalog
from modsynth.engine.modules.mapping import map_dh, snap_length, snap_twist

from tests.modules_helpers import TABLE2_DH

CAT = load_catalog()


def test_table2_maps_to_H1_L4_L4():
    m = map_dh(TABLE2_DH, CAT)
    assert m.labels("HLL") == ["H1", "L4", "L4"]
    assert m.k == [1, 4, 4] and m.ports == ["Ip1", "Ip2", "Ip2"]
    assert [t.method for t in m.twists] == ["slot", "port", "none"]
    assert [t.at for t in m.twists] == ["joint 2", "joint 3", "tool"]
    np.testing.assert_allclose(m.dh[:, [0, 2]], TABLE2_DH[:, [0, 2]], atol=0)  # 0.25 and 0.3 are offered


def test_twist_snapping_paper_cases():
    slot = snap_twist(1.0367, a_nonzero=False, catalog=CAT)
    assert slot.method == "slot" and np.degrees(slot.angle) == pytest.approx(60.0, abs=1e-12)
    # 59.4 deg > 45 deg: pivoted from Ip2's +90 deg zero by -3 slots of 10 deg
    assert (slot.port, slot.zero_deg, slot.slot_index) == ("Ip2", 90.0, -3)
    port = snap_twist(1.0624, a_nonzero=True, catalog=CAT)
    assert port.method == "port" and np.degrees(port.angle) == pytest.approx(60.0, abs=1e-12)
    assert (port.port, port.hole_index) == ("Ip2", 2)


@pytest.mark.parametrize("alpha_deg, a_nonzero, deg, port, slot, hole", [
    (23.0, False, 20.0, "Ip1", 2, None),      # slot in 10 deg steps from Ip1's zero
    (-44.0, False, -40.0, "Ip1", -4, None),
    (-71.0, False, -70.0, "Ip2", 2, None),    # from Ip2's -90 deg zero
    (-46.0, True, -60.0, "Ip2", None, 10),    # port holes in 30 deg steps
    (89.0, True, 90.0, "Ip2", None, 3),
    (4.0, False, 0.0, "Ip1", 0, None),        # snaps to no twist
])
def test_twist_grid(alpha_deg, a_nonzero, deg, port, slot, hole):
    t = snap_twist(np.radians(alpha_deg), a_nonzero, CAT)
    assert np.degrees(t.angle) == pytest.approx(deg, abs=1e-9)
    assert (t.port, t.slot_index, t.hole_index) == (port, slot, hole)
    step = 30.0 if a_nonzero else 10.0
    assert abs(np.degrees(t.angle) - alpha_deg) <= step / 2 + 1e-9


def test_twist_prefers_grid_values_inside_bounds():
    t = snap_twist(1.56, True, CAT, bounds=(-1.5, 1.5))  # nearest 90 deg is outside: 60 deg
    assert np.degrees(t.angle) == pytest.approx(60.0)
    assert np.degrees(snap_twist(1.56, True, CAT).angle) == pytest.approx(90.0)


def test_length_snapping_to_offering():
    offered = CAT.links.parallel.lengths_m.value  # single modules
    assert snap_length(0.1848, offered) == 0.175
    assert snap_length(0.0124, offered) == 0.0   # nearer 0 than the shortest module (0.025 m)
    assert snap_length(-0.26, offered) == -0.25  # sign kept
    assert snap_length(0.61, offered) == 0.5
    assert snap_length(0.49, offered, bounds=(0.0, 0.48)) == 0.475
    series = CAT.links.realizable("parallel")  # up to 3 modules in series
    assert snap_length(0.61, series) == pytest.approx(0.6)
    assert CAT.links.decompose("parallel", 0.6) == [0.5, 0.1]
    assert CAT.links.decompose("parallel", 1.475) == [0.5, 0.5, 0.475]
    assert snap_length(1.7, series) == pytest.approx(1.5)
    # brute force: every sum of 1..3 offered lengths, and nothing else
    sums = {round(x + y + z, 9) for x in offered + [0] for y in offered + [0] for z in offered + [0]} - {0.0}
    assert {round(x, 9) for x in series} == sums
    with pytest.raises(ValueError, match="not realizable"):
        CAT.links.decompose("parallel", 0.0301)


def test_units_follow_the_rules():
    # a != 0 -> k in {3, 4}, else {1, 2}; the base is bolted through Ip1
    dh = np.array([[0.2, 0.5, 0.1], [0.0, 0.35, 0.3], [0.0, 0.0, 0.1], [0.15, 0.0, 0.0]])
    m = map_dh(dh, CAT, Bounds())
    # joint 2 is bolted to row 0's perpendicular link -> Ip2; joint 3 after a slot twist of 20 deg -> Ip1;
    # joint 4 after a = 0, alpha = 0 -> Ip1
    assert m.ports == ["Ip1", "Ip2", "Ip1", "Ip1"]
    assert m.k == [3, 2, 1, 3]
    assert m.labels("HHLL") == ["H3", "H2", "L1", "L3"]
    assert [t.method for t in m.twists] == ["port", "slot", "none", "none"]
    with pytest.raises(ValueError, match="variants"):
        m.labels("HL")
    with pytest.raises(ValueError, match="shape"):
        map_dh(np.zeros((2, 2)), CAT)
