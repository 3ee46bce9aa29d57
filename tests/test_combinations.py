"""H/L sequences, static gravity torques and the ranking."""
import itertools

import numpy as np
import pytest

from modsynth.engine.modules.as_built import build_as_built
from modsynth.engine.modules.catalog import load_catalog
from modsynth.engine.modules.combinations import evaluate, gravity_torques, rank, sequences
from modsynth.engine.composition import compose_modules
from modsynth.engine.synthesis.kinematics import pose_matrix
from modsynth.engine.modules.mass_model import body_poses, build_bodies
from modsynth.engine.modules.mapping import map_dh

from tests.modules_helpers import TABLE2_DH, TABLE2_THETA, paper_spec, table2_synthesis
from modsynth.engine.task import prepare_task

CAT = load_catalog()


def _brute_force(n, run=4):
    """All H/L strings with no L before an H and no run longer than ``run``."""
    out = set()
    for s in itertools.product("HL", repeat=n):
        s = "".join(s)
        if "LH" not in s and "H" * (run + 1) not in s and "L" * (run + 1) not in s:
            out.add(s)
    return out


def test_counts_match_paper_formula():
    counts = [len(sequences(n)) for n in range(2, 9)]
    assert counts == [3, 4, 5, 4, 3, 2, 1]
    assert counts == [5 - abs(n - 4) for n in range(2, 9)]
    for n in range(1, 10):
        assert set(sequences(n)) == _brute_force(n)
    assert sequences(3) == ["HHH", "HHL", "HLL", "LLL"]


def _potential(bodies, dh, q, base, g=9.81):
    poses = body_poses(dh, q[None], base)[0]
    return sum(b.mass * g * (poses[k] @ np.append(b.com, 1.0))[2] for k, b in enumerate(bodies))


def test_gravity_torque_is_the_gradient_of_the_potential():
    m = map_dh(TABLE2_DH, CAT)
    base = pose_matrix([0.1, -0.2, 0.3], [0.3, -0.2, 0.5])
    bodies = build_bodies(m, "HHL", CAT, 0.04, 0.7)
    tau = gravity_torques(bodies, m.dh, TABLE2_THETA, base, 9.81)
    h = 1e-6
    for j, q in enumerate(TABLE2_THETA):
        fd = [(_potential(bodies, m.dh, q + h * e, base) - _potential(bodies, m.dh, q - h * e, base)) / (2 * h)
              for e in np.eye(3)]
        np.testing.assert_allclose(tau[j], fd, atol=1e-7)


@pytest.fixture(scope="module")
def table2_as_built():
    spec = paper_spec(payload_kg=0.0)
    return spec, build_as_built(prepare_task(spec), TABLE2_DH, TABLE2_THETA)


def _rank(spec, ab, cat):
    return rank(ab.mapping, cat, ab.theta, np.eye(4), spec.link_width, spec.payload_kg)


def test_ranking_rule(table2_as_built):
    spec, ab = table2_as_built
    combos = _rank(spec, ab, CAT)
    assert {c.variants for c in combos} == set(sequences(3))
    feas = [c for c in combos if c.feasible]
    assert feas and combos[:len(feas)] == feas
    assert [c.mass_kg for c in feas] == sorted(c.mass_kg for c in feas)
    for c in combos:  # feasibility is exactly "every torque within the nominal torque"
        nominal = np.array([CAT.actuators[v].nominal_torque_nm for v in c.variants])
        assert c.feasible == bool(np.all(np.abs(c.torques) <= nominal))
        assert c.peak_torque_ratio == pytest.approx(np.max(np.abs(c.torques) / nominal))
    assert combos[0].variants == "LLL"  # lightest, and the torques allow it without payload


def test_weaker_light_actuator_changes_ranking_as_torques_say(table2_as_built):
    spec, ab = table2_as_built
    default = {c.variants: c for c in _rank(spec, ab, CAT)}
    peak_l = {s: max((np.abs(c.torques[:, i]).max() for i, v in enumerate(s) if v == "L"), default=0.0)
              for s, c in default.items()}
    weak = 0.5 * peak_l["LLL"]  # LLL's Light joints cannot hold the arm any more
    combos = _rank(spec, ab, load_catalog({"actuators": {"L": {"nominal_torque_nm": weak}}}))
    for c in combos:
        np.testing.assert_allclose(c.torques, default[c.variants].torques)  # torques do not depend on ratings
        h_ok = all(np.abs(c.torques[:, i]).max() <= 12.0 for i, v in enumerate(c.variants) if v == "H")
        assert c.feasible == (h_ok and peak_l[c.variants] <= weak)
    expected = min((s for s in default if peak_l[s] <= weak and default[s].feasible),
                   key=lambda s: default[s].mass_kg)
    assert combos[0].variants == expected != "LLL"


def test_no_feasible_sequence_is_reported(table2_as_built):
    spec, ab = table2_as_built
    combos = rank(ab.mapping, CAT, ab.theta, np.eye(4), spec.link_width, 50.0)
    assert not any(c.feasible for c in combos)
    assert [c.peak_torque_ratio for c in combos] == sorted(c.peak_torque_ratio for c in combos)
    one = evaluate(ab.mapping, "HHH", CAT, ab.theta, np.eye(4), spec.link_width, 50.0)
    assert one.peak_torque_ratio > 1.0


def test_spec_catalog_reaches_the_stage(table2_as_built):
    spec, _ = table2_as_built
    weak = {"name": "weak light", "actuators": {"L": {"nominal_torque_nm": 0.2}}}
    comp = compose_modules(prepare_task(spec.model_copy(update={"catalog": weak})), table2_synthesis())
    assert comp.catalog.name == "weak light" and comp.selected == "HHH"  # joint 3 alone needs > 0.3 N m
    fields = comp.result_fields()["modules"]
    assert fields["catalog"] == "weak light" and fields["selected"] == "HHH"
