"""The paper case end to end through the CLI, and an independent re-check of the as-built arm.

The re-check uses this file's own DH chain and its own FCL link boxes (not the engine's
kinematics, link model or clearance code).
"""
import json

import fcl
import numpy as np
import pinocchio as pin
import pytest
import yourdfpy

from modsynth.engine.modules.catalog import load_catalog

from tests.modules_helpers import dh_chain, paper_spec, pin_q


@pytest.fixture(scope="module")
def run(paper_cli):
    """The session's one real `modsynth design examples/paper_case.json --out OUT` (tests/conftest.py)."""
    out = paper_cli.out
    assert paper_cli.returncode == 0, paper_cli.stderr
    stages = [line[1:].split()[0] for line in paper_cli.stderr.splitlines() if line.startswith("[")]
    first = [stages.index(s) for s in ("search", "planning")]  # both stages report, in order
    assert first == sorted(first)
    return out, json.loads((out / "result.json").read_text())


def test_cli_writes_all_artifacts(run):
    out, result = run
    assert sorted(p.name for p in out.iterdir()) == ["bom.csv", "bom.json", "paths.json", "plots", "result.json",
                                                     "robot.srdf", "robot.urdf", "spec.json", "viewer.html"]
    mods = result["modules"]
    assert mods["selected"] and mods["units"] == json.loads((out / "bom.json").read_text())["units"]
    assert len(mods["combinations"]) == 5 - abs(result["dof"] - 4)
    assert result["as_built"]["feasible"] is True


def _boxes(dh, F, width):
    """FCL boxes of the link segments (d along z_{i-1}, then a along x_i), chain order."""
    boxes = []
    for i, (a, al, d) in enumerate(dh):
        z0, o0, x1, o1 = F[i][:3, 2], F[i][:3, 3], F[i + 1][:3, 0], F[i + 1][:3, 3]
        mid = o0 + d * z0
        for p, q, R, L in ((o0, mid, np.column_stack([x1, np.cross(z0, x1), z0]), abs(d)),
                           (mid, o1, np.column_stack([F[i + 1][:3, 1], F[i + 1][:3, 2], x1]), abs(a))):
            boxes.append(None if L < 1e-4 else
                         fcl.CollisionObject(fcl.Box(width, width, L), fcl.Transform(R, (p + q) / 2)))
    return boxes


def _dist(o1, o2):
    req = fcl.DistanceRequest(enable_signed_distance=True)
    return fcl.distance(o1, o2, req, fcl.DistanceResult())


def test_as_built_rechecked_independently(run):
    _, result = run
    spec = paper_spec()
    ab = result["as_built"]
    dh = np.array([[r["a"], r["alpha"], r["d"]] for r in ab["dh"]])
    cat = load_catalog()
    mods = [0.0] + cat.links.parallel.lengths_m.value  # up to 3 modules in series
    offered = {round(x + y + z, 9) for x in mods for y in mods for z in mods}
    assert all(round(abs(v), 9) in offered for v in dh[:, [0, 2]].ravel())
    for row, tw in zip(dh, ab["twists"]):
        step = 30.0 if row[0] != 0 else 10.0
        deg = np.degrees(row[1])
        assert abs(deg / step - round(deg / step)) < 1e-9 and tw["angle_deg"] == pytest.approx(deg)
    obstacles = [fcl.CollisionObject(fcl.Box(*o.size), fcl.Transform(np.eye(3), np.array(o.position)))
                 for o in spec.obstacles]  # paper case: axis-aligned boxes
    min_o, min_s = np.inf, np.inf
    for j, (q, tsl) in enumerate(zip(ab["joint_values"], spec.task_locations)):
        F = dh_chain(dh, q)
        err = np.linalg.norm(F[-1][:3, 3] - tsl.position)
        assert err <= spec.position_tolerance
        assert err == pytest.approx(ab["tsl_errors"][j]["position"], abs=1e-9)
        solid = [b for b in _boxes(dh, F, spec.link_width) if b is not None]
        min_o = min([min_o] + [_dist(b, o) for b in solid for o in obstacles])
        min_s = min([min_s] + [_dist(solid[s], solid[t]) for s in range(len(solid))
                               for t in range(s + 2, len(solid))])
    assert min_o >= spec.safety_margin and min_o == pytest.approx(ab["min_obstacle_clearance"], abs=1e-6)
    if np.isfinite(min_s):
        assert min_s >= spec.safety_margin and min_s == pytest.approx(ab["min_self_clearance"], abs=1e-6)


def test_urdf_of_the_paper_case(run):
    out, result = run
    ab, mods = result["as_built"], result["modules"]
    dh = np.array([[r["a"], r["alpha"], r["d"]] for r in ab["dh"]])
    robot = yourdfpy.URDF.load(str(out / "robot.urdf"), load_meshes=False, build_collision_scene_graph=False)
    model = pin.buildModelFromUrdf(str(out / "robot.urdf"))
    data = model.createData()
    sel = next(c for c in mods["combinations"] if c["variants"] == mods["selected"])
    for q, tau in zip(ab["joint_values"], sel["torques_nm"]):
        q = np.array(q)
        robot.update_cfg(q)
        np.testing.assert_allclose(robot.get_transform("tool", "world"), dh_chain(dh, q)[-1], atol=1e-9)
        np.testing.assert_allclose(pin.computeGeneralizedGravity(model, data, pin_q(model, q)), tau, atol=1e-6)
    # every URDF collision element (joint-module cylinders too) against the obstacles
    obstacles = [fcl.CollisionObject(fcl.Box(*o.size), fcl.Transform(np.eye(3), np.array(o.position)))
                 for o in paper_spec().obstacles]
    least = np.inf
    for q in ab["joint_values"]:
        robot.update_cfg(np.array(q))
        for name, link in robot.link_map.items():
            for c in link.collisions:
                g = c.geometry
                shape = fcl.Box(*g.box.size) if g.box is not None else fcl.Cylinder(g.cylinder.radius, g.cylinder.length)
                T = robot.get_transform(name, "world") @ c.origin
                obj = fcl.CollisionObject(shape, fcl.Transform(T[:3, :3], T[:3, 3]))
                least = min([least] + [_dist(obj, o) for o in obstacles])
    assert least == pytest.approx(mods["min_collision_clearance"], abs=1e-6)
    assert least >= paper_spec().safety_margin


def test_path_energy_matches_pinocchio(run):
    """energy_j of the exported sequence = sum |tau dq| along paths.json with pinocchio's
    gravity torques of robot.urdf at each step's midpoint."""
    out, result = run
    mods = result["modules"]
    model = pin.buildModelFromUrdf(str(out / "robot.urdf"))
    data = model.createData()
    model.gravity.linear = np.array([0.0, 0.0, -9.81])
    ref = 0.0
    for seg in json.loads((out / "paths.json").read_text())["segments"]:
        q = np.array([p["q"] for p in seg["points"]])
        for a, b in zip(q[:-1], q[1:]):
            tau = pin.computeGeneralizedGravity(model, data, pin_q(model, 0.5 * (a + b)))
            ref += float(np.sum(np.abs(tau * (b - a))))
    exported = next(c for c in mods["combinations"] if c["variants"] == mods["exported"])
    assert exported["energy_j"] == pytest.approx(ref, rel=1e-9, abs=1e-12)
    assert ref > 0
    assert all(c["energy_j"] >= 0 for c in mods["combinations"])
