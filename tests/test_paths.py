"""Process paths (spec ``paths``, CoBRA ``follow``): the tool follows a prescribed path,
under a process wrench, with the fewest joints.

The end-to-end cases run the CLI (import-cobra, design) and re-check the files apart from the
engine (tests/path_reference.py: pinocchio FK of robot.urdf at every exported follow state,
each pose met in order within its tolerance, joint steps <= 1 deg, clear by delta, RNEA with
the wrench within the nominal torques).
"""
from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from pydantic import ValidationError

from modsynth.engine.limits import format_validation_error
from modsynth.engine.path_layout import expand, subsample
from modsynth.engine.spec import TaskSpec
from modsynth.engine.task import prepare_task
from modsynth.engine.synthesis.objective import Evaluator, make_problem
from modsynth.worker.cli import main
from tests.path_reference import recheck_paths
from tests.service_harness import cluster_factory, JOB_WAIT_S  # noqa: F401

ROOT = Path(__file__).resolve().parents[1]
TRAJ_1 = ROOT / "tests" / "data" / "cobra" / "traj_1.json"
STRONG = {"actuators": {"H": {"nominal_torque_nm": 400.0, "max_torque_nm": 800.0},
                        "L": {"nominal_torque_nm": 300.0, "max_torque_nm": 600.0}}}


def _line(n: int, start, end, **tol) -> list[dict]:
    a, b = np.asarray(start, float), np.asarray(end, float)
    return [{"position": (a + (b - a) * i / (n - 1)).tolist(), **tol} for i in range(n)]


def _thrust_spec(force: float, catalog=None) -> dict:
    """A 0.1 m line at 0.45 m from the base, pushed along it (tangential to the base's axis): 0.45 x force N m at joint 1."""
    return {"paths": [{"poses": _line(200, [0.45, -0.05, 0.3], [0.45, 0.05, 0.3], position_tolerance=0.002),
                       "wrench": {"force": [0.0, force, 0.0]}}],
            "dof_candidates": [2, 3, 4, 5], "time_limit_s": 120, **({"catalog": catalog} if catalog else {})}


def _files(out: Path) -> dict[str, str]:
    return {f: (out / f).read_text() for f in ("robot.urdf", "robot.srdf", "paths.json")}


def test_traj_1_imports_designs_and_is_followed_pose_by_pose(tmp_path: Path) -> None:
    spec_path, out = tmp_path / "spec.json", tmp_path / "out"
    assert main(["import-cobra", str(TRAJ_1), "--out", str(spec_path)]) == 0
    spec = json.loads(spec_path.read_text())
    assert spec["task_locations"] == [] and len(spec["paths"]) == 1 and len(spec["paths"][0]["poses"]) == 1000
    assert main(["design", str(spec_path), "--out", str(out), "--quiet"]) == 0
    result = json.loads((out / "result.json").read_text())
    assert result["status"] == "succeeded", result["reason"]
    assert all(c["ok"] for c in result["checks"].values()), result["checks"]
    assert result["dof"] <= 3  # a planar 3R arm with parallel axes traces the line at a fixed orientation
    assert "path" in result["checks"] and result["task_sequence"][0] == {"path": 0, "pose": 0}
    got = recheck_paths(spec, result, _files(out), tmp_path)
    assert got[0]["worst_position_error_m"] <= 0.001 and got[0]["max_step_deg"] <= 1.0


def test_a_thrust_the_catalog_cannot_hold_is_refused_naming_the_force(tmp_path: Path) -> None:
    spec_path, out = tmp_path / "spec.json", tmp_path / "out"
    spec_path.write_text(json.dumps(_thrust_spec(400.0)))
    assert main(["design", str(spec_path), "--out", str(out), "--quiet"]) != 0
    result = json.loads((out / "result.json").read_text())
    assert result["status"] == "infeasible"
    why = result["checks"]["torque"]["reason"]
    assert "path 0" in why and "400.0" in why and "joint 1" in why and "nominal 12.0 N m" in why, why
    assert result["seconds"] < 3.0


def test_a_strong_catalog_holds_the_thrust_rechecked_by_rnea(tmp_path: Path) -> None:
    spec_path, out = tmp_path / "spec.json", tmp_path / "out"
    spec = TaskSpec.model_validate(_thrust_spec(400.0, STRONG)).model_dump(mode="json")
    spec_path.write_text(json.dumps(spec))
    assert main(["design", str(spec_path), "--out", str(out), "--quiet"]) == 0
    result = json.loads((out / "result.json").read_text())
    assert result["status"] == "succeeded", result["reason"]
    assert result["checks"]["path"]["ok"], result["checks"]["path"]
    got = recheck_paths(spec, result, _files(out), tmp_path)  # RNEA with the wrench within the nominal
    # the wrench is what loads joint 1: pinocchio's torque there is about 0.45 m x 400 N, by far above gravity
    seg = next(s for s in json.loads((out / "paths.json").read_text())["segments"] if s.get("kind") == "follow")
    tau1 = np.abs(np.array(seg["torques_nm"])[:, 0])
    assert 150.0 < tau1.max() < 200.0 and 0.3 < got[0]["peak_torque_ratio"] <= 1.0


def test_a_path_between_tsls_among_obstacles_at_its_speed(tmp_path: Path) -> None:
    """TSL 0, a 0.2 m line at 0.05 m/s under a 5 N push down, TSL 1, beside a box: planned moves and the follow join up."""
    line = _line(300, [0.35, -0.1, 0.25], [0.35, 0.1, 0.25], orientation_rpy=[math.pi, 0, 0],
                 orientation_tolerance=0.02, position_tolerance=0.002)
    spec = TaskSpec.model_validate({
        "task_locations": [{"position": [0.25, -0.2, 0.35]}, {"position": [0.2, 0.25, 0.35]}],
        "paths": [{"poses": line, "after": 0, "speed": 0.05, "wrench": {"force": [0, 0, -5.0]}}],
        "obstacles": [{"type": "box", "position": [0.35, 0.0, 0.1], "size": [0.2, 0.4, 0.2]}],
        "time_limit_s": 200}).model_dump(mode="json")
    spec_path, out = tmp_path / "spec.json", tmp_path / "out"
    spec_path.write_text(json.dumps(spec))
    assert main(["design", str(spec_path), "--out", str(out), "--quiet"]) == 0
    result = json.loads((out / "result.json").read_text())
    assert result["status"] == "succeeded" and all(c["ok"] for c in result["checks"].values()), result["reason"]
    kinds = [s.get("kind") for s in json.loads((out / "paths.json").read_text())["segments"]]
    assert kinds == [None, "follow", None]
    recheck_paths(spec, result, _files(out), tmp_path)
    follow = next(s for s in result["planning"]["segments"] if s.get("kind") == "follow")
    assert follow["duration_s"] >= 0.2 / 0.05  # no faster than the tool speed asked


@pytest.mark.parametrize("path, field, words", [
    ({"poses": [{"position": [0.3, 0, 0.3]}]}, "paths.0.poses", "at least 2"),
    ({"poses": _line(3, [0.3, 0, 0.3], [0.3, 0.1, 0.3]), "after": 5}, "paths.0.after", "index of a TSL"),
    ({"poses": _line(3, [0.3, 0, 0.3], [0.3, 0.1, 0.3]), "speed": 0.1, "times": [0, 1, 2]}, "paths.0", "either speed"),
    ({"poses": _line(3, [0.3, 0, 0.3], [0.3, 0.1, 0.3]), "times": [0, 2, 1]}, "paths.0", "must not decrease"),
    ({"poses": _line(3, [0.3, 0, 0.3], [0.3, 0.1, 0.3]), "wrench": {"force": [0, 0, "x"]}}, "paths.0.wrench.force.2",
     ""),
    ({"poses": _line(3, [0.3, 0, 0.3], [0.3, 0.1, 0.3]), "speed": -1}, "paths.0.speed", "greater than 0"),
])
def test_a_bad_path_names_the_field(path: dict, field: str, words: str, tmp_path: Path) -> None:
    with pytest.raises(ValidationError) as e:
        TaskSpec.model_validate({"task_locations": [{"position": [0.3, 0.0, 0.2]}], "paths": [path]})
    text = format_validation_error(e.value)
    assert f"{field}" in text and words in text, text
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"task_locations": [{"position": [0.3, 0.0, 0.2]}], "paths": [path]}))
    assert main(["design", str(bad), "--out", str(tmp_path / "out"), "--quiet"]) == 2


def test_a_task_needs_a_tsl_or_a_path() -> None:
    with pytest.raises(ValidationError) as e:
        TaskSpec.model_validate({"task_locations": []})
    assert "task_locations: give at least one TSL or one path" in format_validation_error(e.value)


def test_paths_are_placed_among_the_tsls_and_returns_follow_their_tsl() -> None:
    tsls = [{"position": [0.3, 0.0, 0.3]}, {"position": [0.2, 0.2, 0.3]}, {"returns_to": 0}]
    paths = [{"poses": _line(50, [0.3, 0, 0.3], [0.3, 0.1, 0.3]), "after": 0, "wrench": {"force": [0, 0, -5.0]}},
             {"poses": _line(5, [0.2, 0.2, 0.3], [0.2, 0.25, 0.3]), "after": -1}]
    spec, layout = expand(TaskSpec.model_validate({"task_locations": tsls, "paths": paths}))
    kinds = [r[0] if r[0] == "tsl" else f"p{r[1]}" for r in layout.rows]
    assert kinds[0] == "p1" and kinds[-1] == "tsl" and kinds.count("tsl") == 3
    first_tsl = kinds.index("tsl")
    assert kinds[first_tsl + 1] == "p0"  # path 0 right after TSL 0
    last = spec.task_locations[-1]
    assert last.returns_to == first_tsl  # the index of TSL 0's row
    assert np.all(layout.wrenches[[k for k, r in enumerate(layout.rows) if r[:2] == ("path", 0)], 2] == -5.0)
    assert not spec.paths and len(spec.task_locations) == len(layout.rows)


def test_the_samples_bound_what_they_skip() -> None:
    """Brute force: every skipped pose's distance to the samples' polyline is within the reported bound."""
    t = np.linspace(0, 1, 400)
    poses = [{"position": [0.3 + 0.1 * math.cos(3 * s), 0.1 * math.sin(3 * s), 0.3], "position_tolerance": 0.003}
             for s in t]
    spec = TaskSpec.model_validate({"paths": [{"poses": poses}]})
    idx, skipped = subsample(spec.paths[0].poses, np.full(400, 0.003), np.full(400, 0.01))
    P = np.array([p["position"] for p in poses])
    worst = 0.0
    for a, b in zip(idx, idx[1:]):
        for i in range(a + 1, b):
            ab = P[b] - P[a]
            u = np.clip((P[i] - P[a]) @ ab / (ab @ ab), 0, 1)
            worst = max(worst, float(np.linalg.norm(P[a] + u * ab - P[i])))
    assert idx[0] == 0 and idx[-1] == 399 and len(idx) <= 8
    assert worst <= skipped["max_position_deviation_m"] + 1e-12


def test_the_continuity_term_has_its_exact_jacobian() -> None:
    poses = _line(60, [0.3, 0.0, 0.3], [0.2, 0.2, 0.3], orientation_rpy=[0, 0, 0])
    task = prepare_task(TaskSpec.model_validate({"paths": [{"poses": poses}]}))
    prob = make_problem(task, 4)
    ev = Evaluator(prob)
    x = np.random.default_rng(3).uniform(prob.lo, prob.hi)
    r, J = ev.pose(x)
    assert len(r) == prob.N * 12 + len(prob.steps) * 4 and np.any(r[prob.N * 12:] > 0)
    eps = 1e-6
    for i in range(3 * 4, prob.nx, 5):  # joint-value columns
        y = x.copy()
        y[i] += eps
        fd = (ev.residual(y) - ev.residual(x - (y - x))) / (2 * eps)
        assert np.allclose(J[prob.N * 12:, i], fd[prob.N * 12:], atol=1e-4)


def test_the_api_takes_paths(cluster_factory, tmp_path: Path) -> None:  # noqa: F811
    """A real server and worker on SQLite: a bad path is a 422 naming its field; the thrust path
    with the strong catalog designs to succeeded, its files re-checked apart from the engine."""
    c = cluster_factory(f"sqlite:///{tmp_path / 'paths.db'}")
    c.start_api(workers=1)
    bad = {"paths": [{"poses": _line(3, [0.3, 0, 0.3], [0.3, 0.1, 0.3]), "after": 2}]}
    r = c.http.post("/designs", json=bad)
    assert r.status_code == 422, r.text
    assert r.json()["fields"][0]["field"] == "paths.0.after", r.text
    r = c.http.post("/designs", json=_thrust_spec(400.0, STRONG))
    assert r.status_code == 202, r.text
    acc = r.json()
    job = c.wait_status(acc["job_id"], {"succeeded", "failed", "cancelled"}, timeout=JOB_WAIT_S)
    assert job["status"] == "succeeded", c.logs()
    spec, result, files = c.design_outputs(acc["id"])
    assert result["status"] == "succeeded" and result["checks"]["path"]["ok"], result["reason"]
    recheck_paths(spec, result, files, tmp_path)


def test_the_srdf_names_a_path_sample_state_by_its_path_and_pose(tmp_path: Path) -> None:
    """With a path before TSL 0, the SRDF's group states are the user's TSL indices and the samples' path poses."""
    from modsynth.engine.composition import compose_modules, export_srdf, disabled_pairs
    from modsynth.engine.synthesis.search import synthesize

    spec = TaskSpec.model_validate({"task_locations": [{"position": [0.3, 0.0, 0.3]}],
                                    "paths": [{"poses": _line(20, [0.25, -0.1, 0.3], [0.25, 0.1, 0.3]), "after": -1}]})
    task = prepare_task(spec)
    syn = synthesize(task).to_dict()
    comp = compose_modules(task, syn)
    srdf = export_srdf(task, comp, comp.as_built.theta, disabled_pairs(task, comp))
    names = [r for r in task.layout.rows]
    want = [f"tsl_{r[1]}" if r[0] == "tsl" else f"path_{r[1]}_pose_{r[2]}" for r in names]
    assert want[-1] == "tsl_0" and want[0] == "path_0_pose_0"
    assert [line.split('"')[1] for line in srdf.splitlines() if "<group_state " in line] == want
