"""An independent re-check of a design's followed paths, from its files (apart from the engine).

pinocchio reads robot.urdf (FK of its ``tool`` frame, RNEA with the process wrench as an
external force on the last joint, its collision geometry: tests/job_reference.py's Arm).
For every path of the spec (JSON) and its ``follow`` segment in paths.json:
  * every pose of the path is met, in order, by the state whose ``pose`` is its index, within
    the pose's tolerance by the spec's text (tests/job_reference.py's tsl_misses);
  * no joint moves more than 1 deg between consecutive states;
  * every state clears every obstacle by delta and no SRDF-enabled pair touches;
  * at every timed state, pinocchio's RNEA(q, qd, qdd, f_ext) is within each joint's nominal
    torque (the catalog's, or the spec's custom catalog over it);
  * no joint outruns its module's no-load speed between time stamps;
and the TSL rows (result.json's task_sequence) meet their TSLs, and each segment of paths.json
starts where the one before it ends.
"""
from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pinocchio as pin

from tests.job_reference import CATALOG, Arm, tsl_misses
from tests.modules_helpers import pin_q


def _actuators(spec: dict) -> dict:
    act = {k: dict(v) for k, v in CATALOG["actuators"].items()}
    for k, v in ((spec.get("catalog") or {}).get("actuators") or {}).items():
        act.setdefault(k, {}).update(v)
    return act


def rnea_with_wrench(arm: Arm, q, qd, qdd, wrench) -> np.ndarray:
    """pinocchio's joint torques (n,) [N m] at q, qd, qdd with the wrench (6,) [N, N m] (world
    frame, at the tool point, acting on the arm) applied as an external force of the tool's joint."""
    model, data = arm.model, arm.data
    pq = pin_q(model, q)
    pin.framesForwardKinematics(model, data, pq)
    tool = model.frames[arm.tool]
    j = tool.parentJoint
    oMj = data.oMi[j]
    p_tool = data.oMf[arm.tool].translation
    f, tau = np.asarray(wrench[:3], float), np.asarray(wrench[3:], float)
    moment = tau + np.cross(p_tool - oMj.translation, f)  # about the joint's origin, world axes
    fext = [pin.Force.Zero() for _ in range(model.njoints)]
    fext[j] = pin.Force(oMj.rotation.T @ f, oMj.rotation.T @ moment)
    return np.asarray(pin.rnea(model, data, pq, np.asarray(qd, float), np.asarray(qdd, float), fext))


def recheck_paths(spec: dict, result: dict, files: dict[str, str], tmp: Path) -> dict:
    """Assert the module doc's checks; returns per path {worst_error (normalized), max_step_deg,
    min_clearance_m, peak_torque_ratio}."""
    arm = Arm(spec, files["robot.urdf"], files["robot.srdf"], tmp)
    segs = [s for s in json.loads(files["paths.json"])["segments"] if s.get("kind") == "follow"]
    act = _actuators(spec)
    variants = result["modules"]["selected"]
    nominal = np.array([act[v]["nominal_torque_nm"] for v in variants])
    vmax = np.array([act[v]["no_load_speed_rpm"] * 2 * math.pi / 60 for v in variants])
    out = {}
    assert len(segs) == len(spec["paths"]), "one follow segment per path"
    Q_rows = np.asarray(result["planning"]["joint_values"], dtype=float)
    for k, row in enumerate(result["task_sequence"]):  # the TSLs among the rows, met at their states
        if "tsl" in row:
            M = arm.tool_pose(Q_rows[k])
            miss = tsl_misses(spec, spec["task_locations"][row["tsl"]], np.asarray(M.translation),
                              np.asarray(M.rotation))
            assert not miss, (k, row, miss)
    every = json.loads(files["paths.json"])["segments"]
    for a, b in zip(every, every[1:]):  # the motion is one: each segment starts where the one before ends,
        # up to the whole turns of the continuous joints the segment before lists as wrapped (docs/planning.md)
        assert a["to"] == b["from"], (a["from"], a["to"], b["from"])
        turns = (np.asarray(a["points"][-1]["q"]) - np.asarray(b["points"][0]["q"])) / (2 * math.pi)
        assert np.allclose(turns, np.round(turns), atol=1e-9), (a["from"], a["to"], turns)
        wrapped = [name for name, k in zip(a["joint_names"], np.round(turns)) if k != 0]
        assert wrapped == a.get("wrapped_joints", []), (a["from"], a["to"], wrapped, a.get("wrapped_joints"))
    for s in segs:
        path = spec["paths"][s["path"]]
        pts = s["points"]
        Q = np.array([p["q"] for p in pts])
        where = np.array([p["pose"] for p in pts])
        t = np.array([p["t"] for p in pts])
        assert np.all(np.diff(where) >= 0), "the states run along the path in order"
        steps = np.abs(np.diff(Q, axis=0)).max(axis=1)
        assert steps.max() <= math.radians(1.0) + 1e-9, steps.max()
        worst = 0.0
        for i, pose in enumerate(path["poses"]):
            at = np.flatnonzero(where == i)
            assert len(at) == 1, (i, at)
            M = arm.tool_pose(Q[at[0]])
            miss = tsl_misses(spec, pose, np.asarray(M.translation), np.asarray(M.rotation))
            assert not miss, (s["path"], i, miss)
            worst = max(worst, float(np.linalg.norm(np.asarray(M.translation) - pose["position"])))
        clear = math.inf
        for q in Q:
            d, touching = arm.clearance(q)
            assert d >= arm.delta - 1e-6 and not touching, (s["path"], q, d, touching)
            clear = min(clear, d)
        w = [*(path.get("wrench") or {}).get("force", [0, 0, 0]), *(path.get("wrench") or {}).get("torque", [0, 0, 0])]
        peak = 0.0
        for p in pts:
            tau = rnea_with_wrench(arm, p["q"], p["qd"], p["qdd"], w)
            peak = max(peak, float(np.max(np.abs(tau) / nominal)))
        assert peak <= 1.0 + 1e-6, peak
        if len(Q) > 1:
            speed = np.abs(np.diff(Q, axis=0)) / np.maximum(np.diff(t), 1e-12)[:, None]
            assert np.all(speed <= vmax * (1 + 1e-6) + 1e-9), speed.max(axis=0)
        out[s["path"]] = {"worst_position_error_m": worst, "max_step_deg": math.degrees(steps.max()),
                          "min_clearance_m": clear, "peak_torque_ratio": peak}
    return out
