"""Cylinder and sphere obstacles, and mesh obstacles given as files.

References: closed-form distances of a point/segment to a sphere and to a cylinder's
side; python-fcl (the reference check) against the compiled pinocchio/coal check;
trimesh-free readings of the mesh files written here.
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from pydantic import ValidationError

from modsynth.engine.spec import TaskSpec, format_validation_error
from modsynth.worker.cli import load_spec
from modsynth.worker.cli_input import InputError
from modsynth.engine.synthesis.collision import build_scene, exact_clearances, segment_mesh_distances
from modsynth.engine.synthesis.kinematics import forward_kinematics
from modsynth.engine.synthesis.link_model import segments
from modsynth.engine.task import prepare_task

BASE = {"task_locations": [{"position": [0.3, 0.0, 0.3]}]}
SPHERE = {"type": "sphere", "radius": 0.1, "position": [0.5, 0.2, 0.3]}
CYL = {"type": "cylinder", "radius": 0.05, "length": 0.6, "position": [-0.4, 0.1, 0.2], "rpy": [0.0, 0.0, 0.0]}


def test_capsule_clearance_to_sphere_and_cylinder_is_the_closed_form() -> None:
    scene = build_scene(TaskSpec.model_validate({**BASE, "obstacles": [SPHERE, CYL]}))
    r = 0.02
    # a segment along x at height 0.3 passing y = 0: distance to the sphere center is 0.2
    p0, p1 = np.array([[0.3, 0.0, 0.3], [-0.2, 0.1, -0.05]]), np.array([[0.7, 0.0, 0.3], [-0.2, 0.1, 0.45]])
    d, t, n = segment_mesh_distances(p0, p1, r, scene)
    assert d[0, 0] == pytest.approx(0.2 - 0.1 - r, abs=1e-6)
    assert t[0, 0] == pytest.approx(0.5, abs=1e-3)
    # a vertical segment parallel to the cylinder's axis, 0.2 m from it, within its height
    assert d[1, 1] == pytest.approx(0.2 - 0.05 - r, abs=1e-6)
    assert np.allclose(n[1, 1], [1.0, 0.0, 0.0], atol=1e-6)


def test_exact_box_clearance_to_the_primitives_matches_sampling() -> None:
    """The exact link-box clearance (FCL) against a sphere: the least distance of points
    sampled densely on the box surface, minus the radius."""
    spec = TaskSpec.model_validate({**BASE, "obstacles": [SPHERE], "link_width": 0.04})
    dh = np.array([[0.0, 0.0, 0.3], [0.35, 0.0, 0.0]])
    q = np.array([[0.2, 0.3]])
    seg = segments(dh, forward_kinematics(dh, q))
    obst, _ = exact_clearances(seg, 0.04, build_scene(spec))
    s = int(np.nanargmin(np.where(np.isfinite(obst[0, :, 0]), obst[0, :, 0], np.inf)))
    R, c, L = seg.rot[0, s], seg.center()[0, s], float(seg.length[s])
    g = np.linspace(-0.5, 0.5, 81)
    half = np.array([0.02, 0.02, L / 2])
    pts = []
    for ax in range(3):  # the six faces
        for sign in (-1, 1):
            u, v = [k for k in range(3) if k != ax]
            P = np.zeros((len(g) ** 2, 3))
            P[:, u], P[:, v] = (np.repeat(g, len(g)) * 2 * half[u]), (np.tile(g, len(g)) * 2 * half[v])
            P[:, ax] = sign * half[ax]
            pts.append(P)
    world = np.concatenate(pts) @ R.T + c
    sampled = np.min(np.linalg.norm(world - SPHERE["position"], axis=1)) - SPHERE["radius"]
    assert obst[0, s, 0] == pytest.approx(sampled, abs=2e-3)
    assert obst[0, s, 0] <= sampled + 1e-6  # sampling bounds it from above (FCL to ~1e-6)


def test_compiled_check_agrees_with_fcl_on_primitives() -> None:
    from modsynth.engine.motion import validity_pin
    from modsynth.engine.motion.task_motion import make_validator

    if not validity_pin.available():
        pytest.skip("pinocchio/coal not installed")
    spec = TaskSpec.model_validate({**BASE, "obstacles": [
        {**SPHERE, "radius": 0.2, "position": [0.3, 0.0, 0.35]}, {**CYL, "position": [-0.25, 0.0, 0.2], "radius": 0.1},
        {"type": "box", "size": [0.1, 0.1, 0.1],
                                                                          "position": [0.0, 0.4, 0.3]}]})
    dh = np.array([[0.0, 1.2, 0.25], [0.3, -0.7, 0.0], [0.25, 0.0, 0.05]])
    v = make_validator(prepare_task(spec), dh)
    assert v.compiled is not None
    rng = np.random.default_rng(3)
    agree = decided = hits = 0
    for q in rng.uniform(-np.pi, np.pi, (300, 3)):
        c = v.compiled.classify(q)
        if c == validity_pin.AMBIGUOUS:
            continue
        decided += 1
        ref = v.clearance(q)
        ok = ref.obstacle >= spec.safety_margin and ref.self_ >= spec.safety_margin and ref.contact is None
        agree += (c == validity_pin.VALID) == ok
        hits += not ok
    assert decided > 250 and agree == decided and 20 < hits < decided - 20, (decided, hits)


def test_primitive_sizes_are_checked_naming_the_field() -> None:
    with pytest.raises(ValidationError) as e:
        TaskSpec.model_validate({**BASE, "obstacles": [{"type": "sphere", "radius": 0}, {**CYL, "length": -1}]})
    msg = format_validation_error(e.value)
    assert "obstacles.0.sphere.radius" in msg and "obstacles.1.cylinder.length" in msg


def test_viewer_draws_the_primitives_on_their_surfaces() -> None:
    from types import SimpleNamespace

    from modsynth.engine.export.viewer import _obstacles

    spec = TaskSpec.model_validate({**BASE, "obstacles": [SPHERE, CYL]})
    sph, cyl = _obstacles(SimpleNamespace(spec=spec))
    V = np.asarray(sph["vertices"])
    assert np.allclose(np.linalg.norm(V, axis=1), 0.1, atol=1e-9) and sph["faces"]
    V = np.asarray(cyl["vertices"])
    rim = np.abs(np.hypot(V[:, 0], V[:, 1]) - 0.05) < 1e-9
    assert np.all(rim | (np.hypot(V[:, 0], V[:, 1]) < 1e-9)) and np.allclose(np.abs(V[:, 2]), 0.3)


CUBE_V = np.array([[x, y, z] for x in (0, 1) for y in (0, 1) for z in (0, 1)], float)
CUBE_F = [[0, 1, 3], [0, 3, 2], [4, 6, 7], [4, 7, 5], [0, 4, 5], [0, 5, 1],
          [2, 3, 7], [2, 7, 6], [0, 2, 6], [0, 6, 4], [1, 5, 7], [1, 7, 3]]


def _write_obj(path: Path) -> None:
    path.write_text("".join(f"v {x} {y} {z}\n" for x, y, z in CUBE_V)
                    + "".join(f"f {a + 1} {b + 1} {c + 1}\n" for a, b, c in CUBE_F))


def _write_ply(path: Path) -> None:
    head = (f"ply\nformat ascii 1.0\nelement vertex {len(CUBE_V)}\nproperty float x\nproperty float y\n"
            f"property float z\nelement face {len(CUBE_F)}\nproperty list uchar int vertex_indices\nend_header\n")
    path.write_text(head + "".join(f"{x} {y} {z}\n" for x, y, z in CUBE_V)
                    + "".join(f"3 {a} {b} {c}\n" for a, b, c in CUBE_F))


def _write_stl(path: Path) -> None:
    path.write_text("solid cube\n" + "".join(
        "facet normal 0 0 0\nouter loop\n" + "".join(f"vertex {x} {y} {z}\n" for x, y, z in CUBE_V[f])
        + "endloop\nendfacet\n" for f in CUBE_F) + "endsolid cube\n")


@pytest.mark.parametrize("kind", ["stl", "obj", "ply"])
def test_mesh_files_relative_to_the_spec(tmp_path: Path, kind: str) -> None:
    (tmp_path / "meshes").mkdir()
    {"stl": _write_stl, "obj": _write_obj, "ply": _write_ply}[kind](tmp_path / "meshes" / f"cube.{kind}")
    spec_path = tmp_path / "spec.json"
    spec_path.write_text(json.dumps({**BASE, "obstacles": [
        {"type": "mesh", "name": "cube", "file": f"meshes/cube.{kind}", "scale": [0.1, 0.2, 0.3],
         "position": [1.0, 0.0, 0.0]}]}))
    ob = load_spec(str(spec_path)).obstacles[0]
    V, F = np.asarray(ob.vertices), np.asarray(ob.faces)
    want = {tuple(sorted(map(tuple, np.round(CUBE_V[f] * [0.1, 0.2, 0.3], 12)))) for f in CUBE_F}
    got = {tuple(sorted(map(tuple, np.round(V[f], 12)))) for f in F}
    assert got == want and ob.position == [1.0, 0.0, 0.0] and ob.name == "cube"


def test_bad_mesh_files_name_the_field(tmp_path: Path) -> None:
    spec_path = tmp_path / "spec.json"
    for ob, message in [({"type": "mesh", "file": "none.stl"}, "obstacles.0.file: 'none.stl' not found"),
                        ({"type": "mesh", "file": "a.step"}, "obstacles.0.file: 'a.step' is not a mesh file type"),
                        ({"type": "box", "file": "a.stl"}, "obstacles.0.file: only mesh obstacles take a file")]:
        spec_path.write_text(json.dumps({**BASE, "obstacles": [ob]}))
        with pytest.raises(InputError, match=message.replace(".", r"\.").replace("(", r"\(")):
            load_spec(str(spec_path))


def test_a_design_among_a_sphere_and_a_cylinder_passes_the_independent_recheck(tmp_path: Path) -> None:
    """The whole pipeline with primitive obstacles close to the arm (the ball 0.045 m
    beyond a TSL): the design succeeds and tests/job_reference.py's re-check
    (pinocchio FK of the URDF, python-fcl Sphere/Cylinder built from the spec) agrees."""
    from tests.job_reference import recheck_job
    from modsynth.engine.pipeline import run_design

    raw = {"task_locations": [{"position": [0.35, 0.1, 0.3]}, {"position": [0.1, 0.35, 0.3]}],
           "obstacles": [{"type": "sphere", "name": "ball", "radius": 0.06, "position": [0.1, 0.455, 0.3]},
                         {"type": "cylinder", "name": "post", "radius": 0.05, "length": 0.5,
                          "position": [0.2, -0.12, 0.25]}],
           "dof_candidates": [2, 3], "max_starts": 16, "time_limit_s": 120}
    spec = TaskSpec.model_validate(raw)
    out = run_design(spec)
    r = out.result
    assert r["status"] == "succeeded", r["reason"]
    # the primitives matter: the ball's surface is 0.045 m beyond TSL 1, so the link box
    # that ends there comes at least that close
    assert r["as_built"]["min_obstacle_clearance"] <= 0.045 + 1e-9
    recheck_job(spec.model_dump(mode="json"), r, out.artifacts, tmp_path)


def test_mesh_files_uploaded_to_the_api(tmp_path: Path, monkeypatch) -> None:
    """POST /designs/files (the app on a SQLite file): the uploaded STL is inlined into the
    stored spec; a missing upload and a mesh over the limits are 422s naming the field."""
    from fastapi.testclient import TestClient

    from modsynth.service.app import create_app
    from modsynth.service.settings import Settings
    import modsynth.engine.importers.mesh_files as mesh_files

    _write_stl(tmp_path / "cube.stl")
    stl = (tmp_path / "cube.stl").read_bytes()
    spec = {**BASE, "obstacles": [{"type": "mesh", "name": "cube", "file": "cube.stl", "scale": 0.1,
                                   "position": [1.0, 1.0, 0.0]}]}
    from modsynth.worker.task_imports import TaskImports

    with TestClient(create_app(Settings(data_dir=tmp_path / "data"), importer=TaskImports())) as c:
        r = c.post("/designs/files", files={"spec": (None, json.dumps(spec)), "m": ("cube.stl", stl, "model/stl")})
        assert r.status_code == 202, r.text
        ob = c.get(f"/designs/{r.json()['id']}/spec").json()["obstacles"][0]
        V, F = np.asarray(ob["vertices"]), np.asarray(ob["faces"])
        want = {tuple(sorted(map(tuple, np.round(CUBE_V[f] * 0.1, 12)))) for f in CUBE_F}
        assert {tuple(sorted(map(tuple, np.round(V[f], 12)))) for f in F} == want
        r = c.post("/designs/files", files={"spec": (None, json.dumps(spec))})
        assert r.status_code == 422 and r.json()["fields"][0]["field"] == "obstacles.0.file", r.text
        monkeypatch.setattr(mesh_files, "MAX_MESH_VERTICES", 5)
        r = c.post("/designs/files", files={"spec": (None, json.dumps(spec)), "m": ("cube.stl", stl, "model/stl")})
        assert r.status_code == 422 and "at most 5" in r.json()["fields"][0]["message"], r.text
        r = c.post("/designs/files", json=spec)
        assert r.status_code == 422 and "multipart/form-data" in r.text


def test_shallow_capsule_sphere_penetration_does_not_abort() -> None:
    """FCL's signed distance (libccd EPA) aborted the process on this capsule (a link's
    clearance capsule, seen in a synthesis) 0.65 mm inside a sphere; the clearance is the
    collide query's depth, and agrees with the closed form segment-to-center distance."""
    import fcl
    from modsynth.engine.synthesis.collision import fcl_signed

    R = np.array([[-0.0, 0.99603444338850377626, -0.088968463984456166993],
                  [0.66793950647341326921, 0.066211716199673559258, 0.74126434173643274139],
                  [0.74421557071325317168, -0.059425551925475293691, -0.66529075454743813456]])
    t = np.array([0.10510734714400392364, 0.2975298433760784067, 0.33993745598275981745])
    r, L, c = 0.028284271247461897913, 0.12097388871332097338, np.array([0.1, 0.43, 0.3])
    capsule = fcl.CollisionObject(fcl.Capsule(r, L), fcl.Transform(R, t))
    ball = fcl.CollisionObject(fcl.Sphere(0.06), fcl.Transform(np.eye(3), c))
    d, _, _ = fcl_signed(capsule, ball)
    a, b = t - R[:, 2] * L / 2, t + R[:, 2] * L / 2
    s = np.clip((c - a) @ (b - a) / ((b - a) @ (b - a)), 0.0, 1.0)
    assert d == pytest.approx(np.linalg.norm(a + s * (b - a) - c) - 0.06 - r, abs=1e-6) and d < 0
