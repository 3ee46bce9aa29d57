"""A TSL's ``tolerance`` as CoBRA's list of bounds (engine/tolerance.py, engine/projections.py).

Per projection and frame, the tolerance model accepts exactly the sampled poses that Timor's
definition accepts, re-done apart from the engine in tests/timor_reference.py; the
projections' gradients match finite differences; the residuals the optimizer and the IK use
vanish inside and grow outside; and the IK lands inside bounds in two frames.
"""
from __future__ import annotations

import numpy as np
import pytest
from pydantic import ValidationError
from scipy.spatial.transform import Rotation

from modsynth.engine.limits import format_validation_error
from modsynth.engine.motion.chain import Chain
from modsynth.engine.motion.ik import solve_ik
from modsynth.engine.projections import PROJECTIONS, project
from modsynth.engine.spec import TaskSpec
from modsynth.engine.tolerance import tolerances_of
from tests import timor_reference

RPY = [0.3, -0.5, 1.1]
NOMINAL = np.eye(4)
NOMINAL[:3, :3], NOMINAL[:3, 3] = Rotation.from_euler("xyz", RPY).as_matrix(), [0.5, 0.2, 0.6]
# one interval per projection: about half of the sampled poses inside
INTERVALS = {"x": [-0.01, 0.015], "y": [-0.02, 0.005], "z": [-0.012, 0.012], "r_cyl": [0.008, 0.025],
             "phi_cyl": [-1.0, 2.0], "r_sph": [0.015, 0.035], "theta": [0.6, 2.0], "phi_sph": [-2.5, 0.4],
             "N_x": [-0.05, 0.08], "N_y": [-0.1, 0.03], "N_z": [-0.06, 0.06], "Theta_R": [0.06, 0.2]}


def _samples(n: int, seed: int = 0) -> np.ndarray:
    """(n, 4, 4) tool poses about NOMINAL: offsets within 0.03 m per axis, rotation vectors up to 0.2 rad."""
    rng = np.random.default_rng(seed)
    T = np.repeat(NOMINAL[None], n, axis=0)
    T[:, :3, 3] += rng.uniform(-0.03, 0.03, (n, 3))
    v = rng.normal(size=(n, 3))
    v *= (rng.uniform(0, 0.2, n) / np.linalg.norm(v, axis=1))[:, None]
    T[:, :3, :3] = Rotation.from_rotvec(v).as_matrix() @ NOMINAL[:3, :3]
    return T


def _model(bounds: list[dict]):
    spec = TaskSpec.model_validate({"task_locations": [
        {"position": NOMINAL[:3, 3].tolist(), "orientation_rpy": RPY, "tolerance": bounds}]})
    return tolerances_of(spec).at(0)


@pytest.mark.parametrize("frame", ["nominal", "world"])
@pytest.mark.parametrize("name", PROJECTIONS)
def test_each_projection_accepts_what_timor_accepts(name: str, frame: str) -> None:
    bounds = [{"projection": name, "interval": INTERVALS[name], "frame": frame}]
    T = _samples(2000)
    got = _model(bounds).tile(len(T)).satisfied(T)
    ref = np.array([timor_reference.valid(NOMINAL, t, bounds) for t in T])
    assert 100 <= ref.sum() <= len(T) - 100, ref.sum()
    assert np.array_equal(got, ref), np.flatnonzero(got != ref)[:5]


def test_the_theta_r_shorthand_and_a_composed_tolerance() -> None:
    """Theta_R [0, t] is the geodesic shorthand; bounds in both frames together (Timor's
    PTP_mixed_frames pattern: nominal x, z bands, world z within 1 mm, an N_z band) are their AND."""
    for bounds in ([{"projection": "Theta_R", "interval": [0.0, 0.1]}],
                   [{"projection": "x", "interval": [-0.02, 0.02]}, {"projection": "z", "interval": [-0.025, 0.0]},
                    {"projection": "z", "interval": [-0.004, 0.004], "frame": "world"},
                    {"projection": "N_z", "interval": [-0.1, 0.15]}, {"projection": "r_sph", "interval": [0, 0.03]}]):
        T = _samples(4000, seed=1)
        got = _model(bounds).tile(len(T)).satisfied(T)
        ref = np.array([timor_reference.valid(NOMINAL, t, bounds) for t in T])
        assert 20 <= ref.sum() <= len(T) - 20, ref.sum()
        assert np.array_equal(got, ref)
    model = _model(bounds)
    assert model.general[0] and not model.default[0] and model.oriented[0]


def test_gradients_match_finite_differences() -> None:
    rng = np.random.default_rng(3)
    T = _samples(40, seed=2)
    N, B = len(T), len(PROJECTIONS)
    code, frame = np.tile(np.arange(B), (N, 1)), rng.integers(0, 2, (N, B))
    pd, Rd = np.repeat(NOMINAL[None, :3, 3], N, 0), np.repeat(NOMINAL[None, :3, :3], N, 0)
    _, dp, dw = project(code, frame, pd, Rd, T, grad=True)
    h = 1e-6
    for i in range(3):
        e = np.zeros(3)
        e[i] = h
        for grad, moved in ((dp, lambda T, s: _moved(T, s * e, None)), (dw, lambda T, s: _moved(T, None, s * e))):
            num = (project(code, frame, pd, Rd, moved(T, 1)) - project(code, frame, pd, Rd, moved(T, -1))) / (2 * h)
            assert np.abs(num - grad[..., i]).max() < 1e-5


def _moved(T: np.ndarray, dp, dw) -> np.ndarray:
    T = T.copy()
    if dp is not None:
        T[:, :3, 3] += dp
    if dw is not None:
        T[:, :3, :3] = Rotation.from_rotvec(dw).as_matrix() @ T[:, :3, :3]
    return T


def test_residual_vanishes_inside_and_is_one_on_the_edge() -> None:
    model = _model([{"projection": "r_cyl", "interval": [0.01, 0.03], "frame": "world"}])
    T = np.repeat(NOMINAL[None], 3, axis=0)
    T[:, 0, 3] += [0.02, 0.03, 0.04]  # r_cyl 0.02 (the centre), 0.03 (the edge), 0.04 (u = 2: (2 - 0.5) / 0.5)
    e, dp, _ = model.tile(3).general_residual(T)
    assert np.allclose(e[:, 0], [0.0, 1.0, 3.0]) and np.allclose(dp[0, 0], 0.0) and dp[2, 0, 0] > 0


def test_ik_lands_inside_bounds_in_two_frames() -> None:
    dh = np.array([[0.0, np.pi / 2, 0.3], [0.35, 0.0, 0.0], [0.0, np.pi / 2, 0.0], [0.0, -np.pi / 2, 0.3],
                   [0.0, np.pi / 2, 0.0], [0.0, 0.0, 0.1]])
    chain = Chain.from_dh(dh, np.tile([-np.pi, np.pi], (6, 1)), np.eye(4))
    Td = chain.fk(np.array([0.3, 0.4, -0.2, 0.5, 0.6, -0.1]))
    rpy = Rotation.from_matrix(Td[:3, :3]).as_euler("xyz").tolist()
    bounds = [{"projection": "z", "interval": [-0.001, 0.001], "frame": "world"},
              {"projection": "x", "interval": [-0.02, 0.0]}, {"projection": "r_cyl", "interval": [0.0, 0.015]},
              {"projection": "N_x", "interval": [-0.05, 0.05]}, {"projection": "N_y", "interval": [-0.05, 0.05]}]
    spec = TaskSpec.model_validate({"task_locations": [
        {"position": Td[:3, 3].tolist(), "orientation_rpy": rpy, "tolerance": bounds}]})
    tol = tolerances_of(spec)
    res = solve_ik(chain, tol.position[0], seed_q=np.zeros(6), tolerance=tol, time_budget_s=2.0,
                   rng=np.random.default_rng(0))
    T = chain.fk(res.q)
    assert tol.satisfied(T[None])[0] and timor_reference.valid(Td, T, bounds), (res.message, tol.misses(T[None]))


@pytest.mark.parametrize("bound, words", [
    ({"projection": "r_cyl", "interval": [-0.1, 0.1]}, "r_cyl takes values in [0, inf]"),
    ({"projection": "x", "interval": [0.01, 0.01]}, "lo < hi"),
    ({"projection": "r_cyl", "interval": [0, 0.1], "frame": "tcp"}, "Input should be 'nominal' or 'world'"),
    ({"projection": "rho", "interval": [0, 0.1]}, "Input should be 'x'"),
])
def test_a_bad_bound_names_the_field(bound: dict, words: str) -> None:
    with pytest.raises(ValidationError) as e:
        TaskSpec.model_validate({"task_locations": [{"position": [0.3, 0, 0.2], "tolerance": [bound]}]})
    assert "task_locations.0.tolerance.0." in format_validation_error(e.value)
    assert words in format_validation_error(e.value)
    with pytest.raises(ValidationError, match="give either tolerance"):
        TaskSpec.model_validate({"task_locations": [{"position": [0.3, 0, 0.2], "position_tolerance": 0.01,
                                                     "tolerance": [{"projection": "x", "interval": [0, 0.1]}]}]})


def test_a_tsl_with_bounds_in_both_frames_designs_and_meets_every_bound(tmp_path) -> None:
    """tests/data/cobra/own/mixed_frames_1.json: goal 1 within world z +-1 mm and nominal x, z
    bands (an N_z band, Theta_R), goal 3 in a world cylinder r_cyl <= 10 mm, |z| <= 10 mm with
    nominal N_x, N_y bands. It imports, designs to "succeeded" through the CLI, and the arm of
    robot.urdf (pinocchio FK) meets every bound at the planned joint values by Timor's
    definitions (tests/timor_reference.py, via tests/job_reference.py's whole re-check)."""
    import json
    from pathlib import Path

    from modsynth.worker.cli import main
    from tests.job_reference import Arm, recheck_job

    task = Path(__file__).resolve().parent / "data" / "cobra" / "own" / "mixed_frames_1.json"
    spec_path, out = tmp_path / "spec.json", tmp_path / "out"
    assert main(["import-cobra", str(task), "--out", str(spec_path)]) == 0
    spec = json.loads(spec_path.read_text())
    assert [len(t.get("tolerance") or []) for t in spec["task_locations"]] == [5, 0, 4]
    assert main(["design", str(spec_path), "--out", str(out), "--quiet"]) == 0
    result = json.loads((out / "result.json").read_text())
    assert result["status"] == "succeeded", result["reason"]
    files = {f: (out / f).read_text() for f in ("robot.urdf", "robot.srdf", "paths.json")}
    recheck_job(spec, result, files, tmp_path)
    arm = Arm(spec, files["robot.urdf"], files["robot.srdf"], tmp_path)
    for k in (0, 2):
        tsl = spec["task_locations"][k]
        M = arm.tool_pose(np.asarray(result["planning"]["joint_values"][k]))
        Td = np.eye(4)
        Td[:3, :3], Td[:3, 3] = Rotation.from_euler("xyz", tsl["orientation_rpy"]).as_matrix(), tsl["position"]
        T = np.eye(4)
        T[:3, :3], T[:3, 3] = np.asarray(M.rotation), np.asarray(M.translation)
        assert timor_reference.valid(Td, T, tsl["tolerance"]), timor_reference.misses(Td, T, tsl["tolerance"])


@pytest.mark.parametrize("shorthand, bounds", [
    ({"position_tolerance": 0.02, "orientation_tolerance": 0.05},
     [{"projection": "r_sph", "interval": [0.0, 0.02]}, {"projection": "Theta_R", "interval": [0.0, 0.05]}]),
    ({"position_intervals": {"x": [-0.01, 0.02], "z": [-0.03, 0.0]}, "orientation_tolerance": 0.1},
     [{"projection": "x", "interval": [-0.01, 0.02]}, {"projection": "z", "interval": [-0.03, 0.0]},
      {"projection": "Theta_R", "interval": [0.0, 0.1]}]),
    ({"position_intervals": {"y": [-0.01, 0.01], "frame_rpy": [0.0, 0.0, 0.0]}, "orientation_tolerance": 0.1},
     [{"projection": "y", "interval": [-0.01, 0.01], "frame": "world"}, {"projection": "Theta_R", "interval": [0, 0.1]}]),
])
def test_the_fields_are_shorthands_for_their_bounds(shorthand: dict, bounds: list[dict]) -> None:
    """The spec's fields and the bounds they stand for give the same tolerance model, array for
    array (so the same residuals, checks and designs)."""
    tsl = {"position": NOMINAL[:3, 3].tolist(), "orientation_rpy": RPY}
    a = tolerances_of(TaskSpec.model_validate({"task_locations": [{**tsl, **shorthand}]}))
    b = tolerances_of(TaskSpec.model_validate({"task_locations": [{**tsl, "tolerance": bounds}]}))
    for f in ("position", "rotation", "p_kind", "frame", "lo", "hi", "o_kind", "angle", "axis"):
        assert np.allclose(getattr(a, f), getattr(b, f), atol=1e-12), f
    assert np.isnan(a.radius[0]) == np.isnan(b.radius[0]) and (np.isnan(a.radius[0]) or a.radius[0] == b.radius[0])
    assert b.g_code.size == 0 or (b.g_code < 0).all()
    T = _samples(500, seed=4)
    assert np.array_equal(a.tile(500).satisfied(T), b.tile(500).satisfied(T))
