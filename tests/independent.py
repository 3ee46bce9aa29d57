"""An independent checker of designs: its own FK (tests.known_arm.chain), its own
link boxes and its own python-fcl objects, written apart from the engine's code path.
"""
from __future__ import annotations

import fcl
import numpy as np

from tests.known_arm import chain


def _rpy(r, p, y):
    cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    Rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    Ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    Rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    return Rz @ Ry @ Rx


def base_T(spec: dict) -> np.ndarray:
    bp = spec.get("base_pose") or {}
    T = np.eye(4)
    T[:3, :3] = _rpy(*(bp.get("rpy") or [0, 0, 0]))
    T[:3, 3] = bp.get("position") or [0, 0, 0]
    return T


def obstacles(spec: dict) -> list:
    out = []
    for ob in spec.get("obstacles", []):
        tf = fcl.Transform(_rpy(*ob.get("rpy", [0, 0, 0])), np.asarray(ob.get("position", [0, 0, 0]), float))
        if ob["type"] == "box":
            out.append(fcl.CollisionObject(fcl.Box(*ob["size"]), tf))
        elif ob["type"] == "cylinder":
            out.append(fcl.CollisionObject(fcl.Cylinder(ob["radius"], ob["length"]), tf))
        elif ob["type"] == "sphere":
            out.append(fcl.CollisionObject(fcl.Sphere(ob["radius"]), tf))
        else:
            m = fcl.BVHModel()
            m.beginModel(len(ob["vertices"]), len(ob["faces"]))
            m.addSubModel(np.asarray(ob["vertices"], float), np.asarray(ob["faces"], np.int32))
            m.endModel()
            out.append(fcl.CollisionObject(m, tf))
    return out


def link_boxes(dh, q, width, base):
    """[(chain index, fcl box object)] for the non-degenerate segments, per the link model."""
    F = [base @ T for T in chain(dh, q)]
    boxes = []
    for i, (a, al, d) in enumerate(dh):
        z0, o0 = F[i][:3, 2], F[i][:3, 3]
        x1, y1, z1 = F[i + 1][:3, 0], F[i + 1][:3, 1], F[i + 1][:3, 2]
        mid = o0 + d * z0
        if abs(d) >= 1e-4:
            R = np.column_stack([x1, np.cross(z0, x1), z0])
            boxes.append((2 * i, fcl.CollisionObject(fcl.Box(width, width, abs(d)),
                                                     fcl.Transform(R, o0 + 0.5 * d * z0))))
        if abs(a) >= 1e-4:
            R = np.column_stack([y1, z1, x1])
            boxes.append((2 * i + 1, fcl.CollisionObject(fcl.Box(width, width, abs(a)),
                                                         fcl.Transform(R, mid + 0.5 * a * x1))))
    return boxes


def signed_distance(o1, o2) -> float:
    req = fcl.DistanceRequest(enable_signed_distance=False)  # signed: libccd EPA can abort
    res = fcl.DistanceResult()
    d = fcl.distance(o1, o2, req, res)
    if d > 0:
        return d
    cres = fcl.CollisionResult()
    fcl.collide(o1, o2, fcl.CollisionRequest(num_max_contacts=32, enable_contact=True), cres)
    return -max([c.penetration_depth for c in cres.contacts], default=0.0)


def check_design(spec: dict, dh, joint_values) -> dict:
    """Tool errors and clearances of a design, computed independently."""
    dh = np.asarray(dh, float)
    base = base_T(spec)
    obs = obstacles(spec)
    w = spec.get("link_width", 0.04)
    pos_err, ori_err, min_o, min_s = [], [], np.inf, np.inf
    for tsl, q in zip(spec["task_locations"], joint_values):
        T = base @ chain(dh, q)[-1]
        pos_err.append(float(np.linalg.norm(T[:3, 3] - tsl["position"])))
        if tsl.get("orientation_rpy") is not None:
            M = _rpy(*tsl["orientation_rpy"]).T @ T[:3, :3]
            ori_err.append(float(np.arccos(np.clip((np.trace(M) - 1) / 2, -1, 1))))
        else:
            ori_err.append(None)
        boxes = link_boxes(dh, q, w, base)
        for _, b in boxes:
            for o in obs:
                min_o = min(min_o, signed_distance(b, o))
        for i in range(len(boxes)):
            for j in range(i + 2, len(boxes)):
                min_s = min(min_s, signed_distance(boxes[i][1], boxes[j][1]))
    return {"position": pos_err, "orientation": ori_err, "min_obstacle": min_o, "min_self": min_s}


def assert_feasible(spec: dict, dh, joint_values) -> dict:
    """Assert every TSL tolerance and every clearance >= safety_margin; return the check."""
    c = check_design(spec, dh, joint_values)
    tp_def = spec.get("position_tolerance", 0.01)
    to_def = spec.get("orientation_tolerance", 0.0175)
    delta = spec.get("safety_margin", 0.005)
    for tsl, ep, eo in zip(spec["task_locations"], c["position"], c["orientation"]):
        assert ep <= (tsl.get("position_tolerance") or tp_def) + 1e-9, c
        if eo is not None:
            assert eo <= (tsl.get("orientation_tolerance") or to_def) + 1e-9, c
    assert c["min_obstacle"] >= delta - 1e-6, c
    assert c["min_self"] >= delta - 1e-6, c
    return c
