"""An independent re-check of a design that is said to do the job, from its files.

Written apart from the engine: pinocchio reads robot.urdf (its FK, its gravity, its
collision geometry placed by pinocchio), python-fcl shapes are made from pinocchio's
geometry objects and measured against the spec's obstacles (tests/independent.py),
the SRDF's enabled pairs are checked with coal, the catalog's torques and speeds are
read from the catalog file.  The four checks:
  reach      pinocchio's tool frame at every planned TSL state within tolerance (every
             tolerance kind of the spec, :func:`tsl_misses`);
  clearance  every URDF collision element >= delta from every obstacle there, and no
             pair the SRDF leaves enabled in contact;
  torque     pinocchio's generalized gravity <= the nominal torque of each joint's module;
  motion     each segment starts and ends at its TSL states (modulo whole turns), every
             1-deg state of its polyline passes the clearance check, and no joint
             outruns its module's no-load speed between time stamps.
"""
from __future__ import annotations

import json
import math
from pathlib import Path

import fcl
import numpy as np
import pinocchio as pin

from tests import timor_reference
from tests.independent import _rpy, obstacles, signed_distance
from tests.modules_helpers import pin_q

CATALOG = json.loads((Path(__file__).resolve().parents[1] / "engine" / "data" / "catalog.json").read_text())


class Arm:
    """pinocchio's model of robot.urdf with the spec's obstacles and the SRDF's pairs."""

    def __init__(self, spec: dict, urdf: str, srdf: str, tmp: Path) -> None:
        (tmp / "check.urdf").write_text(urdf)
        self.model = pin.buildModelFromUrdf(str(tmp / "check.urdf"))
        self.geom = pin.buildGeomFromUrdf(self.model, str(tmp / "check.urdf"), pin.GeometryType.COLLISION)
        self.data = self.model.createData()
        self.gdata = pin.GeometryData(self.geom)
        self.pairs = pin.GeometryModel(self.geom)
        self.pairs.addAllCollisionPairs()
        pin.removeCollisionPairsFromXML(self.model, self.pairs, srdf, False)
        self.pdata = pin.GeometryData(self.pairs)
        self.obstacles = obstacles(spec)
        self.delta = spec.get("safety_margin", 0.005)
        self.tool = self.model.getFrameId("tool")

    def tool_pose(self, q) -> pin.SE3:
        pin.framesForwardKinematics(self.model, self.data, pin_q(self.model, q))
        return self.data.oMf[self.tool]

    def clearance(self, q) -> tuple[float, bool]:
        """(least distance [m] of any URDF collision element to any obstacle, whether an
        SRDF-enabled pair touches) at joint values q."""
        pq = pin_q(self.model, q)
        pin.updateGeometryPlacements(self.model, self.data, self.geom, self.gdata, pq)
        best = math.inf
        for go, M in zip(self.geom.geometryObjects, self.gdata.oMg):
            g = go.geometry
            if hasattr(g, "halfSide"):
                shape = fcl.Box(*(2 * np.asarray(g.halfSide)))
            else:
                shape = fcl.Cylinder(g.radius, 2 * g.halfLength)
            obj = fcl.CollisionObject(shape, fcl.Transform(np.asarray(M.rotation), np.asarray(M.translation)))
            for ob in self.obstacles:
                best = min(best, signed_distance(obj, ob))
        touching = pin.computeCollisions(self.model, self.data, self.pairs, self.pdata, pq, True)
        return best, bool(touching)


def _dense(a: np.ndarray, b: np.ndarray, step: float = math.radians(1.0)) -> np.ndarray:
    k = max(1, math.ceil(float(np.max(np.abs(b - a))) / step))
    return a + (np.arange(k + 1)[:, None] / k) * (b - a)


def tsl_misses(spec: dict, tsl: dict, p: np.ndarray, R: np.ndarray) -> list[str]:
    """How the tool pose (p (3,) [m], R (3, 3)) misses one TSL of the spec (JSON), by the
    spec's text: a sphere or per-axis intervals in the tolerance frame; a geodesic angle
    or the tool z axis within an angle of a direction (roll free)."""
    out = []
    goal = _rpy(*tsl["orientation_rpy"]) if tsl.get("orientation_rpy") is not None else np.eye(3)
    if tsl.get("tolerance"):  # CoBRA's bounds, by Timor's definitions (tests/timor_reference.py)
        Td, T = np.eye(4), np.eye(4)
        Td[:3, :3], Td[:3, 3], T[:3, :3], T[:3, 3] = goal, tsl["position"], R, p
        return timor_reference.misses(Td, T, tsl["tolerance"])
    off = p - np.asarray(tsl["position"], dtype=float)
    iv = tsl.get("position_intervals")
    if iv:
        u = (_rpy(*iv["frame_rpy"]) if iv.get("frame_rpy") is not None else goal).T @ off
        out += [f"{ax} = {u[i]:.5f} outside {iv[ax]}" for i, ax in enumerate("xyz")
                if iv.get(ax) is not None and not iv[ax][0] - 1e-9 <= u[i] <= iv[ax][1] + 1e-9]
    elif np.linalg.norm(off) > (tsl.get("position_tolerance") or spec.get("position_tolerance", 0.01)) + 1e-9:
        out.append(f"position error {np.linalg.norm(off):.5f}")
    axis = tsl.get("tool_axis")
    if axis:
        d = np.asarray(axis["direction"], float) if axis.get("direction") is not None else goal[:, 2]
        tilt = math.acos(np.clip(R[:, 2] @ d / np.linalg.norm(d), -1, 1))
        if tilt > axis["angle"] + 1e-9:
            out.append(f"tool axis tilt {tilt:.5f}")
    elif tsl.get("orientation_rpy") is not None:
        ang = math.acos(np.clip((np.trace(goal.T @ R) - 1) / 2, -1, 1))
        if ang > (tsl.get("orientation_tolerance") or spec.get("orientation_tolerance", 0.0175)) + 1e-9:
            out.append(f"orientation error {ang:.5f}")
    return out


def recheck_job(spec: dict, result: dict, files: dict[str, str], tmp: Path) -> None:
    """Assert the four checks of module doc on result.json and the files of a design."""
    arm = Arm(spec, files["robot.urdf"], files["robot.srdf"], tmp)
    Q = np.asarray(result["planning"]["joint_values"], dtype=float)
    for k, (tsl, q) in enumerate(zip(spec["task_locations"], Q)):
        M = arm.tool_pose(q)
        miss = tsl_misses(spec, tsl, np.asarray(M.translation), np.asarray(M.rotation))
        assert not miss, (k, miss)
        d, touching = arm.clearance(q)
        assert d >= arm.delta - 1e-6 and not touching, (k, d, touching)
    variants = result["modules"]["selected"]
    assert variants is not None
    act = CATALOG["actuators"]
    nominal = np.array([act[v]["nominal_torque_nm"] for v in variants])
    for q in Q:
        tau = pin.computeGeneralizedGravity(arm.model, arm.data, pin_q(arm.model, q))
        assert np.all(np.abs(tau) <= nominal + 1e-6), (tau, nominal)
    vmax = np.array([act[v]["no_load_speed_rpm"] * 2 * math.pi / 60 for v in variants])
    segments = json.loads(files["paths.json"])["segments"]
    assert len(segments) == len(Q) - 1
    turn = 2 * math.pi
    for s in segments:
        P = np.array([p["q"] for p in s["points"]])
        t = np.array([p["t"] for p in s["points"]])
        assert len(P), s.get("reason")
        for end, k in ((P[0], s["from"]), (P[-1], s["to"])):
            off = np.mod(end - Q[k] + math.pi, turn) - math.pi
            assert np.allclose(off, 0.0, atol=1e-6), (s["from"], s["to"], off)
        if len(P) > 1:
            speed = np.abs(np.diff(P, axis=0)) / np.maximum(np.diff(t), 1e-12)[:, None]
            assert np.all(speed <= vmax * (1 + 1e-6) + 1e-9), speed.max(axis=0)
        for a, b in zip(P[:-1], P[1:]):
            for q in _dense(a, b)[1:]:
                d, touching = arm.clearance(q)
                assert d >= arm.delta - 1e-6 and not touching, (s["from"], q, d, touching)
