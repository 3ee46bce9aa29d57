"""Snapping to the hardware, re-solving and re-checking (engine.modules.as_built)."""
import numpy as np
import pytest

from modsynth.engine.modules.as_built import MAX_GRID_TRIALS, build_as_built
from modsynth.engine.modules.catalog import load_catalog
from modsynth.engine.composition import compose_modules

from tests.modules_helpers import TABLE2_DH, TABLE2_THETA, dh_chain, paper_spec
from modsynth.engine.task import prepare_task

CAT = load_catalog()
# a 2-DoF arm the engine synthesized for the paper case (input data): it reaches the three
# TSLs exactly, but only with off-grid lengths and twists
SYN2 = np.array([[0.18482621555867612, -1.5630438192485767, 0.41085709373348267],
                 [0.2457974616012152, 1.1761082800181835, 0.29726980278923915]])
SYN2_THETA = np.array([[-1.7217675693926797, -2.780493316708104], [-1.6822639639894255, 2.663147339914264],
                       [0.7526374734257906, -0.3610993368875608]])


def test_table2_as_built_resolves_joint_values():
    spec = paper_spec()
    ab = build_as_built(prepare_task(spec), TABLE2_DH, TABLE2_THETA)
    assert ab.feasible and [a["step"] for a in ab.attempts] == ["snapped"]
    np.testing.assert_allclose(np.degrees(ab.mapping.dh[:, 1]), [60.0, 60.0, 0.0], atol=1e-12)
    for q, tsl, err in zip(ab.theta, spec.task_locations, ab.evaluation["tsl_errors"]):
        e = np.linalg.norm(dh_chain(ab.mapping.dh, q)[-1][:3, 3] - tsl.position)
        assert e == pytest.approx(err["position"], abs=1e-9) and e <= spec.position_tolerance
    lo, hi = spec.bounds.theta
    assert np.all((ab.theta >= lo) & (ab.theta <= hi))


def test_snapping_that_breaks_the_design_is_reported_and_searched_again():
    spec = paper_spec(position_tolerance=0.004, max_starts=2)
    ab = build_as_built(prepare_task(spec), SYN2, SYN2_THETA)
    steps = [a["step"] for a in ab.attempts]
    assert steps[0] == "snapped" and not ab.attempts[0]["feasible"]
    assert steps[1:3] == ["pulled to the grid", "pulled to the grid (sparse first)"]
    assert not any(a["feasible"] for a in ab.attempts[:3])
    assert 4 <= len(steps) <= 4 + MAX_GRID_TRIALS and "lengths re-optimized" in steps[3:]
    assert set(steps[3:]) <= {"lengths re-optimized", "lengths rounded one at a time"}
    if "lengths rounded one at a time" in steps:  # only after the grid found nothing
        assert steps[-1] == "lengths rounded one at a time" and not any(a["feasible"] for a in ab.attempts[:-1])
    mods = [0.0] + CAT.links.parallel.lengths_m.value  # up to 3 modules in series
    offered = {round(x + y + z, 9) for x in mods for y in mods for z in mods}
    for a in ab.attempts:  # every trial is buildable: grid lengths, the snapped twists
        dh = np.array(a["dh"])  # (the pulled design may have moved to other twists)
        assert all(round(abs(v), 9) in offered for v in dh[:, [0, 2]].ravel())
        if not a["step"].startswith("pulled to the grid"):
            np.testing.assert_allclose(dh[:, 1], np.array(ab.attempts[0]["dh"])[:, 1])
    if ab.feasible:  # a grid trial repaired the design: it is the last one
        assert ab.attempts[-1]["feasible"] and not ab.evaluation["violations"]
    else:  # the best trial is reported, with its violations
        assert ab.evaluation["violations"]
        best = min(ab.attempts, key=lambda a: (len(a["violations"]), a["objective"]))
        assert ab.evaluation["objective"] == pytest.approx(best["objective"])
        syn = {"status": "succeeded", "dh": [dict(zip("a alpha d".split(), r)) for r in SYN2.tolist()],
               "joint_values": SYN2_THETA.tolist()}
        comp = compose_modules(prepare_task(spec), syn)
        assert "does not meet the task" in comp.reason and comp.result_fields()["as_built"]["feasible"] is False
