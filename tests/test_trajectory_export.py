"""``trajectories.json`` / ``.csv`` of ``modsynth export``: positions are paths.json's,
velocities and accelerations agree with finite differences of the positions and stay
within the catalog's speeds and the spec's acceleration limit."""
from __future__ import annotations

import csv
import io
import json
import math
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from tests.test_moveit_export import ROOT, SPEC
from modsynth.engine.export.trajectories import duration_msg, trajectories, trajectories_csv


@pytest.fixture(scope="module")
def exported(moveit_cli, tmp_path_factory) -> tuple[dict, dict, str, dict]:
    """(paths.json, trajectories.json, trajectories.csv, result.json) of a real CLI run."""
    tmp = tmp_path_factory.mktemp("traj")
    # a copy of the session's one real run_design output (tests/conftest.py): export writes into it
    assert moveit_cli.returncode == 0, moveit_cli.stderr
    shutil.copytree(moveit_cli.out, tmp / "out")
    e = subprocess.run([sys.executable, "-m", "modsynth.worker.cli", "export", str(tmp / "out")], cwd=ROOT,
                       capture_output=True, text=True, timeout=120)
    assert e.returncode == 0, e.stderr
    out = tmp / "out"
    return (json.loads((out / "paths.json").read_text()), json.loads((out / "trajectories.json").read_text()),
            (out / "trajectories.csv").read_text(), json.loads((out / "result.json").read_text()))


def _arrays(seg: dict) -> tuple[np.ndarray, ...]:
    pts = seg["joint_trajectory"]["points"]
    t = np.array([p["time_from_start"]["sec"] + p["time_from_start"]["nanosec"] * 1e-9 for p in pts])
    return t, *(np.array([p[k] for p in pts]) for k in ("positions", "velocities", "accelerations"))


def test_positions_and_times_are_paths_json(exported) -> None:
    paths, traj, _, _ = exported
    assert len(traj["segments"]) == len(paths["segments"]) == len(SPEC["task_locations"]) - 1
    for src, seg in zip(paths["segments"], traj["segments"]):
        jt = seg["joint_trajectory"]
        assert (seg["from"], seg["to"], seg["ok"]) == (src["from"], src["to"], True)
        assert jt["joint_names"] == src["joint_names"] and jt["header"]["frame_id"] == "world"
        assert len(jt["points"]) == len(src["points"]) > 2
        for p, s in zip(jt["points"], src["points"]):
            assert p["positions"] == s["q"]  # the same floats
            d = p["time_from_start"]
            assert isinstance(d["sec"], int) and isinstance(d["nanosec"], int) and 0 <= d["nanosec"] < 10**9
            assert d["sec"] + d["nanosec"] * 1e-9 == pytest.approx(s["t"], abs=1e-9)
            assert p["effort"] == [] and len(p["velocities"]) == len(p["accelerations"]) == len(s["q"])


def test_velocities_and_accelerations_match_finite_differences_and_limits(exported) -> None:
    _, traj, _, result = exported
    catalog = json.loads((ROOT / "engine/data/catalog.json").read_text())
    vmax = np.array([catalog["actuators"][u[0]]["no_load_speed_rpm"] * 2 * math.pi / 60
                     for u in result["modules"]["units"]])
    amax = SPEC["planning"]["acceleration_limit"]
    for seg in traj["segments"]:
        t, q, v, a = _arrays(seg)
        dt = np.diff(t)[:, None]
        assert np.all(dt > 0)
        # trapezoid rule: q' = v integrates to the position steps; with |q''| <= amax the
        # error of one step is at most amax dt^2 / 4
        dq_err = np.abs(np.diff(q, axis=0) - 0.5 * (v[1:] + v[:-1]) * dt)
        assert np.all(dq_err <= amax * dt ** 2 / 4 + 1e-12), float(dq_err.max())
        # v' = a: exact for a linear a, off by at most half a jump (<= 2 amax) times dt
        dv_err = np.abs(np.diff(v, axis=0) - 0.5 * (a[1:] + a[:-1]) * dt)
        assert np.all(dv_err <= amax * dt + 1e-12), float(dv_err.max())
        # and the limits, on the values and on the finite differences themselves
        v_fd = np.diff(q, axis=0) / dt
        a_fd = np.diff(v_fd, axis=0) / (0.5 * (dt[1:] + dt[:-1]))
        # time_from_start is rounded to 0.5 ns: that moves a first difference by up to vmax 1e-9 / dt
        # and a second by 4 vmax 0.5e-9 / dt^2
        v_slack, slack = vmax * 1e-9 / float(dt.min()), 4 * float(vmax.max()) * 0.5e-9 / float(dt.min()) ** 2
        assert np.all(np.abs(v) <= vmax * (1 + 1e-9)) and np.all(np.abs(v_fd) <= vmax * (1 + 1e-9) + v_slack)
        assert np.all(np.abs(a) <= amax * (1 + 1e-6)) and np.all(np.abs(a_fd) <= amax * (1 + 1e-6) + slack)
        assert np.all(v[0] == 0) and np.all(v[-1] == 0)  # rest at the TSLs


def test_csv_has_the_json_values(exported) -> None:
    paths, traj, text, _ = exported
    rows = list(csv.reader(io.StringIO(text)))
    names = paths["segments"][0]["joint_names"]
    assert rows[0] == ["segment", "from", "to", "time_from_start"] + [
        f"{j}.{x}" for x in ("position", "velocity", "acceleration") for j in names]
    body = rows[1:]
    assert len(body) == sum(len(s["points"]) for s in paths["segments"])
    k = 0
    for i, (src, seg) in enumerate(zip(paths["segments"], traj["segments"])):
        for s, p in zip(src["points"], seg["joint_trajectory"]["points"]):
            row = body[k]
            k += 1
            assert [int(x) for x in row[:3]] == [i, src["from"], src["to"]] and float(row[3]) == s["t"]
            assert [float(x) for x in row[4:]] == p["positions"] + p["velocities"] + p["accelerations"]


def test_failed_segments_are_kept_with_their_reason() -> None:
    paths = json.dumps({"segments": [
        {"from": 0, "to": 1, "joint_names": ["joint_1"], "points": [{"t": 0.0, "q": [0.1], "qd": [0.0], "qdd": [1.0]},
                                                                     {"t": 1.5, "q": [0.2], "qd": [0.0], "qdd": [-1.0]}]},
        {"from": 1, "to": 2, "joint_names": ["joint_1"], "points": [], "reason": "no path within 5 s"}]})
    doc = trajectories(paths)
    assert [s["ok"] for s in doc["segments"]] == [True, False]
    assert doc["segments"][1]["reason"] == "no path within 5 s" and doc["segments"][1]["joint_trajectory"]["points"] == []
    assert doc["segments"][0]["joint_trajectory"]["points"][1]["time_from_start"] == {"sec": 1, "nanosec": 500000000}
    assert len(trajectories_csv(paths).splitlines()) == 3  # header and the planned segment's two points
    assert duration_msg(1.9999999999) == {"sec": 2, "nanosec": 0}  # nanosec stays below 1e9
    assert duration_msg(0.0) == {"sec": 0, "nanosec": 0}
