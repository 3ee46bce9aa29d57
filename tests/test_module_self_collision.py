"""The validator's module self-collision check (the SRDF's enabled pairs) agrees with
pinocchio + coal on the exported URDF and SRDF, and the planner keeps paths out of it."""
import json

import numpy as np
import pinocchio as pin

from tests.modules_helpers import paper_spec, pin_q, table2_synthesis
from modsynth.engine import composition
from modsynth.engine.motion import task_motion as motion
from modsynth.engine.task import prepare_task


def _arm(tmp_path, **changes):
    spec = paper_spec(**changes)
    comp = composition.compose_modules(prepare_task(spec), table2_synthesis())
    files = composition.export_artifacts(prepare_task(spec), comp)
    (tmp_path / "r.urdf").write_text(files["robot.urdf"])
    model = pin.buildModelFromUrdf(str(tmp_path / "r.urdf"))
    geom = pin.buildGeomFromUrdf(model, str(tmp_path / "r.urdf"), pin.GeometryType.COLLISION)
    geom.addAllCollisionPairs()
    pin.removeCollisionPairsFromXML(model, geom, files["robot.srdf"], False)
    m = comp.as_built.mapping
    atts = motion.module_attachments(m, comp.exported, comp.catalog, spec.link_width)
    pairs = motion.module_self_pairs(prepare_task(spec), m, comp.exported, comp.catalog, composition.disabled_pairs(prepare_task(spec), comp))
    return spec, comp, model, geom, atts, pairs


def test_module_contacts_agree_with_pinocchio(tmp_path):
    spec, comp, model, geom, atts, pairs = _arm(tmp_path, obstacles=[])  # self collision only
    dh = comp.as_built.mapping.dh
    plain = motion.make_validator(prepare_task(spec), dh, atts)
    checked = motion.make_validator(prepare_task(spec), dh, atts, pairs)
    data, gdata = model.createData(), pin.GeometryData(geom)
    rng = np.random.default_rng(3)
    caught = 0
    for q in rng.uniform(-np.pi, np.pi, (400, len(dh))):
        touching = pin.computeCollisions(model, data, geom, gdata, pin_q(model, q), True)
        if touching:  # MoveIt would refuse this state: so must the validator
            assert not checked.is_valid(q), q
        if plain.is_valid(q) and not checked.is_valid(q):  # only the module check refused it
            caught += 1
            assert touching, q
            assert "self collision of the module geometry" in checked.clearance(q).describe(spec.safety_margin)
    print("states refused by the module check alone:", caught)
    assert caught > 0  # the check matters on this arm
    Q = rng.uniform(-np.pi, np.pi, (100, len(dh)))  # the batch path agrees with the one-state path
    np.testing.assert_array_equal(checked.check_many(Q), [checked.is_valid(q) for q in Q])


def test_planned_paths_have_no_module_contact(tmp_path):
    spec, comp, model, geom, atts, pairs = _arm(tmp_path)
    planning, text = motion.run_stage(prepare_task(spec), comp.as_built.mapping.dh, comp.as_built.theta, units=comp.exported,
                                      attachments=atts, self_pairs=pairs)
    assert planning["ok"] and "self collision of" in planning["checked_geometry"]
    data, gdata = model.createData(), pin.GeometryData(geom)
    for s in json.loads(text)["segments"]:
        for p in s["points"]:
            assert not pin.computeCollisions(model, data, geom, gdata, pin_q(model, p["q"]), True), p["q"]
