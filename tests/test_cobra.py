"""CoBRA task import (engine/importers/cobra.py, `modsynth import-cobra`, POST /designs/cobra).

The task files and meshes in tests/data/cobra are the originals (MIT, its LICENSE).  The
references are independent of the converter: the examples' hand conversions of PTP_2 /
PTP_3 (TSLs, tolerances, base), and the STL triangles parsed here from the ASCII STL
text (``vertex x y z`` lines).
"""
from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from modsynth.engine.spec import TaskSpec
from tests import timor_reference
from tests.job_reference import Arm, recheck_job
from tests.service_harness import cluster_factory, wait_for, JOB_WAIT_S  # noqa: F401
from modsynth.worker.cli import main
from modsynth.engine.importers.cobra import convert_task
from modsynth.engine.tolerance import tolerances_of

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT / "tests" / "data" / "cobra"
TASKS = sorted((DATA / "simple").glob("*.json"))


def _rpy(r, p, y):
    cr, sr, cp, sp, cy, sy = math.cos(r), math.sin(r), math.cos(p), math.sin(p), math.cos(y), math.sin(y)
    return np.array([[cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
                     [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
                     [-sp, cp * sr, cp * cr]])


def _import(tmp_path: Path, task: Path, *extra: str) -> tuple[int, dict | None]:
    out = tmp_path / f"{task.stem}.spec.json"
    code = main(["import-cobra", str(task), "--out", str(out), *extra])
    return code, (json.loads(out.read_text()) if code == 0 else None)


def _stl_triangles(path: Path, scale: float) -> np.ndarray:
    """(F, 3, 3) triangle corners [m] of an ASCII STL (as these files are), read without
    trimesh: every ``vertex x y z`` line, three per facet."""
    words = [line.split() for line in path.read_text().splitlines()]
    v = np.array([[float(x) for x in w[1:4]] for w in words if w and w[0] == "vertex"])
    return v.reshape(-1, 3, 3) * scale


def _canonical(tris: np.ndarray) -> np.ndarray:
    """Triangles as sorted rows (each triangle's corners in lexicographic order) for a set compare."""
    t = np.round(tris, 8)
    t = np.array([sorted(map(tuple, tri)) for tri in t]).reshape(len(t), 9)
    return t[np.lexsort(t.T[::-1])]


@pytest.mark.parametrize("task", TASKS, ids=[t.stem for t in TASKS])
def test_every_simple_task_imports(tmp_path: Path, task: Path, capsys) -> None:
    code, spec = _import(tmp_path, task)
    assert code == 0, capsys.readouterr().err
    goals = [g for g in json.loads(task.read_text())["goals"] if g["type"] in ("reach", "at")]
    assert len(spec["task_locations"]) == len(goals)
    if not goals:  # Empty: nothing to design, said so
        assert "no reach, at or follow goals" in capsys.readouterr().err


@pytest.mark.parametrize("name", ["PTP_2", "PTP_3"])
def test_ptp_2_and_3_give_the_examples_tasks(tmp_path: Path, name: str) -> None:
    code, got = _import(tmp_path, DATA / "simple" / f"{name}.json")
    assert code == 0
    want = json.loads((ROOT / "examples" / f"cobra_{name}.json").read_text())
    assert np.allclose(got["base_pose"]["position"], want["base_pose"]["position"], atol=1e-12)
    assert np.allclose(_rpy(*got["base_pose"]["rpy"]), _rpy(*want["base_pose"]["rpy"]), atol=1e-9)
    assert len(got["task_locations"]) == len(want["task_locations"])
    for g, w in zip(got["task_locations"], want["task_locations"]):
        assert g["position"] == w["position"]
        assert np.abs(_rpy(*g["orientation_rpy"]) - _rpy(*w["orientation_rpy"])).max() < 1e-9
        assert (g["position_tolerance"], g["orientation_tolerance"]) == \
            (w["position_tolerance"], w["orientation_tolerance"])
    (go,), (wo,) = got["obstacles"], want["obstacles"]
    assert go["type"] == wo["type"] == "mesh" and go["faces"] == wo["faces"]
    assert np.abs(np.subtract(go["vertices"], wo["vertices"])).max() <= 1e-9
    assert np.abs(np.subtract(go["position"], wo["position"])).max() <= 1e-9
    assert np.allclose(_rpy(*go["rpy"]), _rpy(*wo["rpy"]), atol=1e-12)
    # the example's triangles are the STL's, read independently
    stl = json.loads((DATA / "simple" / f"{name}.json").read_text())["obstacles"][0]["collision"][0]
    ref = _stl_triangles(DATA / stl["parameters"]["file"], stl["parameters"]["scale"])
    V, F = np.asarray(wo["vertices"]), np.asarray(wo["faces"])
    assert np.abs(_canonical(V[F]) - _canonical(ref)).max() <= 1e-8  # rounded to 1e-8 for the sort


def _task(**change) -> dict:
    t = json.loads((DATA / "simple" / "PTP_1.json").read_text())
    t.update(change)
    return t


# a goal pose turned by rpy (0.3, -0.5, 1.1): the nominal and world frames differ
NOMINAL = np.eye(4)
NOMINAL[:3, :3], NOMINAL[:3, 3] = _rpy(0.3, -0.5, 1.1), [0.5, 0.2, 0.6]


def _goal(t: dict, proj: list, tol: list, frames: list | None = None, nominal: list | None = None, k: int = 0) -> None:
    """Give goal k of task t these tolerance projections (and frames, nominal pose)."""
    pose = t["goals"][k]["goalPose"]
    pose.update(toleranceProjection=proj, tolerance=tol)
    if frames is not None:
        pose["toleranceFrame"] = frames
    if nominal is not None:
        pose["nominal"] = nominal


def _cobra_valid(Td: np.ndarray, T: np.ndarray, proj: list, tol: list, frames: list) -> bool:
    """CoBRA's acceptance of tool pose T (4, 4) for the tolerated goal pose Td, re-done from
    Timor's definitions (src/timor/task/Tolerance.py, utilities/frames.py) with scipy, not
    from modsynth: delta = Td^-1 T, in the world frame R_d delta R_d^T; x/y/z its
    translation's components, r_sph their norm, Theta_R its rotation angle, N_x/N_y/N_z
    its rotation vector's components; bounds inclusive up to Timor's rounding error 1e-12."""
    delta = np.linalg.inv(Td) @ T
    A = np.eye(4)
    A[:3, :3] = Td[:3, :3]
    for name, (lo, hi), fr in zip(proj, tol, frames):
        d = delta if fr == "nominal" else A @ delta @ A.T
        if name in ("x", "y", "z", "r_sph"):
            v = np.linalg.norm(d[:3, 3]) if name == "r_sph" else d["xyz".index(name), 3]
        else:
            rv = Rotation.from_matrix(d[:3, :3]).as_rotvec()
            v = np.linalg.norm(rv) if name == "Theta_R" else rv["N_x N_y N_z".split().index(name)]
        if not lo - 1e-12 <= v <= hi + 1e-12:
            return False
    return True


def _rotz(g: float) -> np.ndarray:
    return np.array([[math.cos(g), -math.sin(g), 0], [math.sin(g), math.cos(g), 0], [0, 0, 1]])


def _samples(Td: np.ndarray, n: int, seed: int = 0) -> np.ndarray:
    """(n, 4, 4) tool poses about Td: offsets within 0.025 m per world axis; rotations a random
    rotation vector of up to 0.15 rad, or (every third) a pure roll of any angle about the
    nominal tool axis."""
    rng = np.random.default_rng(seed)
    T = np.repeat(Td[None], n, axis=0)
    T[:, :3, 3] += rng.uniform(-0.025, 0.025, (n, 3))
    v = rng.normal(size=(n, 3))
    v *= (rng.uniform(0, 0.15, n) / np.linalg.norm(v, axis=1))[:, None]
    turn = Rotation.from_rotvec(v).as_matrix()
    turn[::3] = [_rotz(g) for g in rng.uniform(-math.pi, math.pi, len(turn[::3]))]
    T[:, :3, :3] = Td[:3, :3] @ turn
    return T


PI8 = 3.14159265  # as the CoBRA files write pi
EXACT = {  # projections, tolerances, frames -> the TSL fields expected (besides the position)
    "x/y/z in the nominal frame, Theta_R": (
        ["x", "y", "z", "Theta_R"], [[-0.01, 0.02], [-0.005, 0.005], [-0.02, 0.01], [0, 0.1]], None,
        {"position_intervals": {"x": [-0.01, 0.02], "y": [-0.005, 0.005], "z": [-0.02, 0.01]},
         "orientation_tolerance": 0.1}),
    "x/z in the world frame, position only": (
        ["x", "z"], [[-0.01, 0.01], [-0.02, 0.005]], ["world", "world"],
        {"position_intervals": {"x": [-0.01, 0.01], "z": [-0.02, 0.005], "frame_rpy": [0.0, 0.0, 0.0]},
         "orientation_rpy": None}),
    "free roll: N_x = N_y = [0, 0]": (
        ["r_sph", "N_x", "N_y", "N_z"], [[0, 0.02], [0, 0], [0, 0], [-PI8, PI8]], None,
        {"position_tolerance": 0.02, "tool_axis": {"angle": 1e-3}}),
    "N intervals implied by Theta_R": (
        ["r_sph", "Theta_R", "N_z", "N_x"], [[0, 0.02], [0, 0.1], [-0.2, 0.2], [-0.1, 0.15]],
        ["nominal", "nominal", "nominal", "world"], {"position_tolerance": 0.02, "orientation_tolerance": 0.1}),
    "a box inside r_sph": (
        ["r_sph", "x", "y", "z", "x"], [[0, 0.05], [-0.01, 0.02], [-0.01, 0.01], [-0.01, 0.01], [-0.02, 0.015]], None,
        {"position_intervals": {"x": [-0.01, 0.015], "y": [-0.01, 0.01], "z": [-0.01, 0.01]}, "orientation_rpy": None}),
    "r_sph inside a box": (
        ["r_sph", "x", "Theta_R"], [[0, 0.01], [-0.02, 0.02], [0, 0.1]], None,
        {"position_tolerance": 0.01, "orientation_tolerance": 0.1}),
}


@pytest.mark.parametrize("case", EXACT, ids=list(EXACT))
def test_tolerance_projections_import_exactly(case: str) -> None:
    """Each supported projection set imports to the TSL fields, and engine.tolerance accepts
    exactly the poses CoBRA's definition (re-done here) accepts, on 3,000 sampled poses with
    both outcomes well represented; the free roll's exact tool axis is widened to 1 mrad."""
    proj, tol, frames, want = EXACT[case]
    t = _task()
    _goal(t, proj, tol, frames, NOMINAL.tolist())
    spec = convert_task(t, lambda *_: b"")
    tsl = spec["task_locations"][0]
    assert {k: tsl.get(k) for k in want if k != "position_intervals"} == \
        {k: v for k, v in want.items() if k != "position_intervals"}
    if "position_intervals" in want:
        iv = dict(tsl["position_intervals"])
        frame = _rpy(*iv.pop("frame_rpy"))
        wf = want["position_intervals"].get("frame_rpy")
        assert np.allclose(frame, NOMINAL[:3, :3] if wf is None else _rpy(*wf), atol=1e-12)
        assert iv == {k: v for k, v in want["position_intervals"].items() if k != "frame_rpy"}
    model = tolerances_of(TaskSpec.model_validate(spec)).at(0)
    T = _samples(NOMINAL, 3000)
    got = model.tile(len(T)).satisfied(T)
    ref = np.array([_cobra_valid(NOMINAL, x, proj, tol, frames or ["nominal"] * len(proj)) for x in T])
    assert 30 <= ref.sum() <= len(T) - 30, ref.sum()
    assert not np.any(ref & ~got), np.flatnonzero(ref & ~got)[:5]  # never refuses what CoBRA accepts
    # and accepts nothing more, but for the documented width of the exact tool axis
    tilt = np.arccos(np.clip(T[:, :3, 2] @ NOMINAL[:3, 2], -1, 1))
    wider = got & ~ref
    assert not np.any(wider & ~(tilt <= 1e-3 if "tool_axis" in want else False)), np.flatnonzero(wider)[:5]


def test_free_roll_note_and_width() -> None:
    """The exact tool axis of N_x = N_y = [0, 0] is widened to AXIS_WIDTH (said in the
    description): a tilt of 0.5 mrad is inside the TSL though CoBRA refuses it; 2 mrad is out of both."""
    proj, tol = ["r_sph", "N_x", "N_y"], [[0, 0.02], [0, 0], [0, 0]]
    t = _task()
    _goal(t, proj, tol, None, NOMINAL.tolist())
    spec = convert_task(t, lambda *_: b"")
    assert "N_x = N_y = [0, 0] (the tool axis exactly the nominal's z, the roll free) became tool_axis within " \
           "0.001 rad" in spec["description"]
    model = tolerances_of(TaskSpec.model_validate(spec)).at(0)
    for tilt, inside in ((5e-4, True), (2e-3, False)):
        T = NOMINAL.copy()
        T[:3, :3] = NOMINAL[:3, :3] @ _rotz(2.0) @ Rotation.from_rotvec([tilt, 0, 0]).as_matrix()
        assert bool(model.satisfied(T[None])[0]) is inside
        assert not _cobra_valid(NOMINAL, T, proj, tol, ["nominal"] * 3)


UNSUPPORTED = {
    "follow goal without poses": (lambda t: t["goals"].append({"ID": "9", "type": "follow", "trajectory": {}}),
                                  "goals[2] (ID '9', type 'follow').trajectory.pose: must be a list"),
    "unknown goal": (lambda t: t["goals"].append({"ID": "9", "type": "grasp"}),
                     "goals[2] (ID '9', type 'grasp'): goal type 'grasp' is not supported"),
    "zero-width x": (lambda t: _goal(t, ["x", "Theta_R"], [[0.01, 0.01], [0, 0.1]]),
                     "goalPose.tolerance[0]: the interval of 'x' has zero width"),
    "frame tree": (lambda t: _goal(t, ["r_sph"], [[0, 0.01]], ["tcp"]),
                   "goalPose.toleranceFrame[0]: 'tcp' is not supported"),
    "a projection Timor lacks": (lambda t: _goal(t, ["rho"], [[0, 0.01]]),
                                 "goalPose.toleranceProjection[0]: 'rho' is not a projection Timor defines"),
    "r_cyl below zero": (lambda t: _goal(t, ["r_cyl"], [[-0.01, 0.01]]),
                         "goalPose.tolerance[0]: the interval of 'r_cyl' must lie in [0, inf]"),
    "no position bound": (lambda t: _goal(t, ["Theta_R"], [[0, 0.1]]), "the position must be bounded"),
    "unknown constraint": (lambda t: t["constraints"].append({"type": "maxEnergy"}),
                           "constraints[4] (type 'maxEnergy'): constraint type 'maxEnergy' is not supported"),
    "composed geometry": (lambda t: t["obstacles"].append({"ID": "7", "collision": [{"type": "composed"}]}),
                          "obstacles[0] (ID '7').collision[0]: geometry type 'composed' is not supported"),
}

# bounds no shorthand expresses: they import as the TSL's tolerance (a list of bounds), as they are
AS_BOUNDS = {
    "N_z rotation-vector bound": (["r_sph", "N_z"], [[0, 0.02], [-0.05, 0.1]], None),
    # Timor's tests/data/sample_tasks/simple/PTP_mixed_frames.json, goal 1 (MIT): z in two frames, N_z [0.999, 1]
    "PTP_mixed_frames goal": (["x", "z", "z", "N_z", "Theta_R"],
                              [[-0.01, 0.01], [-0.05, -0.01], [-0.001, 0.001], [0.999, 1.0], [0, 3.14159265]],
                              ["nominal", "nominal", "world", "nominal", "nominal"]),
    "sphere cut by a box": (["r_sph", "x"], [[0, 0.02], [-0.005, 0.005]], None),
    "cylinder, phi and theta": (["r_cyl", "phi_cyl", "z", "theta", "Theta_R"],
                                [[0, 0.02], [-2, 2], [-0.02, 0.02], [0.3, 2.8], [0, 0.12]],
                                ["world", "nominal", "world", "nominal", "nominal"]),
    "bounded roll (N_x, N_y zero width)": (["r_sph", "N_x", "N_y", "N_z"], [[0, 0.02], [0, 0], [0, 0], [-1, 1]], None),
}


def _mixed_samples(n: int) -> np.ndarray:
    """(n, 4, 4) poses about NOMINAL near the PTP_mixed_frames goal's narrow region: nominal
    x, z offsets about their bands, y chosen to put the world z within +-1.5 mm, a turn of
    0.99..1.01 rad about the nominal z and a tilt of up to 3 mrad."""
    rng = np.random.default_rng(1)
    Rd = NOMINAL[:3, :3]
    ux, uz, wz = rng.uniform(-0.015, 0.015, n), rng.uniform(-0.055, -0.005, n), rng.uniform(-0.0015, 0.0015, n)
    uy = (wz - Rd[2, 0] * ux - Rd[2, 2] * uz) / Rd[2, 1]
    T = np.repeat(NOMINAL[None], n, axis=0)
    T[:, :3, 3] += (Rd @ np.stack([ux, uy, uz])).T
    tilt = Rotation.from_rotvec(rng.normal(size=(n, 3)) * 0.0017).as_matrix()
    T[:, :3, :3] = Rd @ np.array([_rotz(g) for g in rng.uniform(0.99, 1.01, n)]) @ tilt
    return T


@pytest.mark.parametrize("case", AS_BOUNDS, ids=list(AS_BOUNDS))
def test_other_bounds_import_as_the_tsls_tolerance(case: str) -> None:
    """The bounds become the TSL's tolerance; the model accepts exactly what Timor's
    definitions (tests/timor_reference.py) accept on sampled poses, but a zero-width N
    interval, which is widened by 1 mrad either way (said in the description)."""
    proj, tol, frames = AS_BOUNDS[case]
    frames = frames or ["nominal"] * len(proj)
    t = _task()
    _goal(t, proj, tol, frames, NOMINAL.tolist())
    spec = convert_task(t, lambda *_: b"")
    tsl = spec["task_locations"][0]
    widened = [lo == hi for lo, hi in tol]
    want = [{"projection": p, "interval": [lo - 1e-3, hi + 1e-3] if w else [lo, hi], "frame": f}
            for p, (lo, hi), f, w in zip(proj, tol, frames, widened)]
    assert tsl["tolerance"] == want and tsl["orientation_rpy"] is not None
    assert ("widened by 0.001 rad" in spec["description"]) == any(widened)
    model = tolerances_of(TaskSpec.model_validate(spec)).at(0)
    T = _mixed_samples(3000) if case.startswith("PTP_mixed") else _samples(NOMINAL, 3000)
    got = model.tile(len(T)).satisfied(T)
    bounds = [{"projection": p, "interval": iv, "frame": f} for p, iv, f in zip(proj, tol, frames)]
    ref = np.array([timor_reference.valid(NOMINAL, x, bounds) for x in T])
    assert not np.any(ref & ~got)  # never refuses what CoBRA accepts
    if not any(widened):
        assert 30 <= ref.sum() <= len(T) - 30, ref.sum()
        assert np.array_equal(got, ref)
    else:  # accepts more only within the widening
        assert np.array_equal(got, np.array([timor_reference.valid(NOMINAL, x, want) for x in T]))


@pytest.mark.parametrize("case", UNSUPPORTED, ids=list(UNSUPPORTED))
def test_unsupported_elements_exit_2_naming_them(tmp_path: Path, case: str, capsys) -> None:
    edit, message = UNSUPPORTED[case]
    t = _task()
    edit(t)
    path = tmp_path / "task.json"
    path.write_text(json.dumps(t))
    assert main(["import-cobra", str(path), "--out", str(tmp_path / "s.json")]) == 2
    assert message in capsys.readouterr().err
    assert not (tmp_path / "s.json").exists()


def test_order_pause_return_and_primitives(tmp_path: Path) -> None:
    """allGoalsFulfilledInOrder reorders, a pause is the previous TSL's dwell, returnTo
    repeats a pose, and box/cylinder/sphere obstacles keep their sizes and poses."""
    t = _task()
    t["constraints"].append({"type": "allGoalsFulfilledInOrder", "order": ["2", "1"]})
    t["goals"] += [{"ID": "3", "type": "pause", "duration": 0.4}, {"ID": "4", "type": "returnTo", "returnToGoal": "2"}]
    pose = [[0, -1, 0, 0.5], [1, 0, 0, 0.25], [0, 0, 1, 1.0], [0, 0, 0, 1]]
    t["obstacles"] = [{"ID": "b", "name": "crate", "collision": [
        {"type": "box", "parameters": {"x": 0.1, "y": 0.2, "z": 0.3}, "pose": pose},
        {"type": "cylinder", "parameters": {"r": 0.05, "z": 0.4}, "pose": pose},
        {"type": "sphere", "parameters": {"r": 0.07}, "pose": pose}]}]
    path = tmp_path / "task.json"
    path.write_text(json.dumps(t))
    code, spec = _import(tmp_path, path)
    assert code == 0
    tsl = spec["task_locations"]
    assert [x["position"] for x in tsl] == [[2.0, 2.0, 3.0], [1.0, 1.0, 3.0], [2.0, 2.0, 3.0]]
    assert [x["dwell_s"] for x in tsl] == [0.0, 0.4, 0.0]
    box, cyl, sph = spec["obstacles"]
    assert (box["type"], box["size"], cyl["type"], cyl["radius"], cyl["length"], sph["type"], sph["radius"]) == \
        ("box", [0.1, 0.2, 0.3], "cylinder", 0.05, 0.4, "sphere", 0.07)
    for ob in spec["obstacles"]:
        assert ob["position"] == [0.5, 0.25, 1.0]
        assert np.allclose(_rpy(*ob["rpy"]), np.asarray(pose)[:3, :3], atol=1e-12)


def test_missing_mesh_file_names_it(tmp_path: Path, capsys) -> None:
    t = json.loads((DATA / "simple" / "PTP_3.json").read_text())
    path = tmp_path / "PTP_3.json"  # no assets/ beside it
    path.write_text(json.dumps(t))
    assert main(["import-cobra", str(path), "--out", str(tmp_path / "s.json")]) == 2
    assert "obstacles[0] (ID '1001').collision[0].parameters.file: 'assets/QUASER_MV205_v3_compressed.stl' " \
           "not found" in capsys.readouterr().err
    assert main(["import-cobra", str(path), "--assets", str(DATA / "assets"), "--out", str(tmp_path / "s.json")]) == 0


def _post_cobra(c, task: dict, files: dict, options: dict):
    parts = {"task": ("task.json", json.dumps(task), "application/json"),
             "options": (None, json.dumps(options))}
    parts.update({f"mesh{k}": (name, data, "model/stl") for k, (name, data) in enumerate(files.items())})
    return c.http.post("/designs/cobra", files=parts)


def test_cobra_task_posted_to_the_api_is_designed(cluster_factory, tmp_path: Path) -> None:  # noqa: F811
    """A real server and worker on SQLite: PTP_1 (plus a pause, goal 1 with x/y/z intervals and
    a free roll) as the CoBRA media type runs to a design that succeeds and passes the
    independent re-check and CoBRA's own definition of its goals, the pause a wait in
    paths.json; an unsupported goal is a 422 naming
    it; the mesh task as multipart is accepted with its uploaded STL."""
    c = cluster_factory(f"sqlite:///{tmp_path / 'cobra.db'}")
    c.start_api(workers=1)
    bad = _task()
    bad["goals"][1]["type"] = "grasp"
    r = c.http.post("/designs/cobra", content=json.dumps(bad),
                    headers={"Content-Type": "application/vnd.cobra.task+json"})
    assert r.status_code == 422, r.text
    assert r.json()["fields"][0]["field"] == "goals[1] (ID '2', type 'grasp')"
    task = _task()
    free = (["x", "y", "z", "N_x", "N_y"], [[-0.01, 0.01], [-0.01, 0.01], [-0.005, 0.01], [0, 0], [0, 0]])
    _goal(task, *free)  # goal 1: a box in its frame and a free roll
    task["goals"].insert(1, {"ID": "p", "type": "pause", "duration": 0.4})  # a dwell at goal 1
    r = c.http.post("/designs/cobra", content=json.dumps(task),
                    headers={"Content-Type": "application/vnd.cobra.task+json"})
    assert r.status_code == 202, r.text
    acc = r.json()
    job = c.wait_status(acc["job_id"], {"succeeded", "failed", "cancelled"}, timeout=JOB_WAIT_S)
    assert job["status"] == "succeeded", c.logs()
    spec, result, files = c.design_outputs(acc["id"])
    assert result["status"] == "succeeded", result["reason"]
    assert spec["base_pose"]["position"] == [1.0, 2.0, 3.0] and len(spec["task_locations"]) == 2
    recheck_job(spec, result, files, tmp_path)
    assert [t["dwell_s"] for t in spec["task_locations"]] == [0.4, 0.0]
    # the as-built tool poses (pinocchio FK of the URDF) meet the CoBRA goals by Timor's definition:
    # goal 2 in full, goal 1's box, and its tool axis within the documented 1 mrad
    arm = Arm(spec, files["robot.urdf"], files["robot.srdf"], tmp_path)
    (T1, T2) = [arm.tool_pose(q).homogeneous for q in result["planning"]["joint_values"]]
    nominal = [np.asarray(g["goalPose"]["nominal"], float) for g in task["goals"] if "goalPose" in g]
    g2 = task["goals"][2]["goalPose"]
    assert _cobra_valid(nominal[1], T2, g2["toleranceProjection"], g2["tolerance"], ["nominal"] * 2)
    assert _cobra_valid(nominal[0], T1, free[0][:3], free[1][:3], ["nominal"] * 3)
    assert math.acos(min(1.0, T1[:3, 2] @ nominal[0][:3, 2])) <= 1e-3 + 1e-9
    assert json.loads(files["paths.json"])["waits"] == [{"tsl": 0, "seconds": 0.4}]
    # the CNC task with its STL uploaded: accepted and converted (not run here: the design is long)
    t3 = json.loads((DATA / "simple" / "PTP_3.json").read_text())
    stl = (DATA / "assets" / "QUASER_MV205_v3_compressed.stl").read_bytes()
    r = _post_cobra(c, t3, {"QUASER_MV205_v3_compressed.stl": stl}, {"dof_candidates": [3]})
    assert r.status_code == 202, r.text
    spec3 = c.http.get(f"/designs/{r.json()['id']}/spec").json()
    assert len(spec3["obstacles"][0]["faces"]) == len(_stl_triangles(DATA / "assets" /
                                                                     "QUASER_MV205_v3_compressed.stl", 1.0))
    c.http.post(f"/jobs/{r.json()['job_id']}/cancel")
    r = _post_cobra(c, t3, {}, {})
    assert r.status_code == 422 and "was not uploaded" in r.text


def test_unread_keys_are_refused_not_dropped(tmp_path: Path, capsys) -> None:
    t = _task()
    t["goals"][0]["goalPose"]["velocity"] = [0, 0, 0]
    path = tmp_path / "task.json"
    path.write_text(json.dumps(t))
    assert main(["import-cobra", str(path), "--out", str(tmp_path / "s.json")]) == 2
    assert "goals[0] (ID '1', type 'at').goalPose.velocity: not supported here" in capsys.readouterr().err


def test_options_add_design_settings_but_not_task_fields(tmp_path: Path, capsys) -> None:
    opts = tmp_path / "options.json"
    opts.write_text(json.dumps({"dof_candidates": [3, 4], "link_width": 0.05}))
    code, spec = _import(tmp_path, DATA / "simple" / "PTP_1.json", "--options", str(opts))
    assert code == 0 and spec["dof_candidates"] == [3, 4] and spec["link_width"] == 0.05
    opts.write_text(json.dumps({"base_pose": {"position": [0, 0, 0]}}))
    assert _import(tmp_path, DATA / "simple" / "PTP_1.json", "--options", str(opts))[0] == 2
    assert "options.base_pose: defined by the CoBRA task, not an option" in capsys.readouterr().err
