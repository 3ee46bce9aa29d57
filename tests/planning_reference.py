"""Independent references for the planning tests: own DH FK, own link boxes, own FCL.

Written from the documented conventions only (standard DH T_i = Rz(theta) Tz(d) Tx(a)
Rx(alpha); the link model of worker/link_model.py's docstring), so the tests do not
re-use the code they check.
"""
from __future__ import annotations

import fcl
import numpy as np

MIN_SEGMENT = 1e-4  # [m], from the link model's definition


def rpy_matrix(r: float, p: float, y: float) -> np.ndarray:
    """URDF rpy: R = Rz(y) Ry(p) Rx(r)."""
    cx, sx, cy, sy, cz, sz = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    Rx = np.array([[1, 0, 0], [0, cx, -sx], [0, sx, cx]])
    Ry = np.array([[cy, 0, sy], [0, 1, 0], [-sy, 0, cy]])
    Rz = np.array([[cz, -sz, 0], [sz, cz, 0], [0, 0, 1]])
    return Rz @ Ry @ Rx


def dh_frames(dh: np.ndarray, q: np.ndarray, base: np.ndarray) -> list[np.ndarray]:
    """Frames 0..n of one configuration, one joint at a time."""
    frames = [np.asarray(base, dtype=float)]
    for (a, al, d), th in zip(dh, q):
        Rz = np.array([[np.cos(th), -np.sin(th), 0, 0], [np.sin(th), np.cos(th), 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]])
        Tz = np.eye(4)
        Tz[2, 3] = d
        Tx = np.eye(4)
        Tx[0, 3] = a
        Rx = np.array([[1, 0, 0, 0], [0, np.cos(al), -np.sin(al), 0], [0, np.sin(al), np.cos(al), 0], [0, 0, 0, 1]])
        frames.append(frames[-1] @ Rz @ Tz @ Tx @ Rx)
    return frames


def link_boxes(dh: np.ndarray, q: np.ndarray, base: np.ndarray, width: float) -> list[tuple[int, fcl.CollisionObject]]:
    """(segment index, FCL box) of every non-degenerate segment, chain order."""
    F = dh_frames(dh, q, base)
    out = []
    for i, (a, _, d) in enumerate(dh):
        o0, z0 = F[i][:3, 3], F[i][:3, 2]
        Ri = F[i + 1][:3, :3]
        x1 = Ri[:, 0]
        mid = o0 + d * z0
        specs = [(2 * i, o0, mid, np.column_stack([x1, np.cross(z0, x1), z0]), abs(d)),
                 (2 * i + 1, mid, F[i + 1][:3, 3], np.column_stack([Ri[:, 1], Ri[:, 2], x1]), abs(a))]
        for s, p0, p1, R, L in specs:
            if L >= MIN_SEGMENT:
                box = fcl.Box(width, width, L)
                out.append((s, fcl.CollisionObject(box, fcl.Transform(R, 0.5 * (p0 + p1)))))
    return out


def obstacle_objects(spec) -> list[fcl.CollisionObject]:
    """FCL objects of the spec's box and mesh obstacles."""
    objs = []
    for ob in spec.obstacles:
        tf = fcl.Transform(rpy_matrix(*ob.rpy), np.asarray(ob.position, dtype=float))
        if ob.type == "box":
            objs.append(fcl.CollisionObject(fcl.Box(*ob.size), tf))
        else:
            m = fcl.BVHModel()
            m.beginModel(len(ob.vertices), len(ob.faces))
            m.addSubModel(np.asarray(ob.vertices, dtype=float), np.asarray(ob.faces, dtype=np.int32))
            m.endModel()
            objs.append(fcl.CollisionObject(m, tf))
    return objs


def _dist(o1, o2) -> float:
    d = fcl.distance(o1, o2, fcl.DistanceRequest())
    if d <= 0 or fcl.collide(o1, o2, fcl.CollisionRequest()):
        return min(d, 0.0)
    return d


def clearances(dh, q, base, width, obstacles) -> tuple[float, float]:
    """(min obstacle clearance, min self clearance) [m]; collision counts as <= 0."""
    boxes = link_boxes(np.asarray(dh, dtype=float), q, base, width)
    obst = min((_dist(b, o) for _, b in boxes for o in obstacles), default=np.inf)
    selfc = min((_dist(boxes[i][1], boxes[j][1]) for i in range(len(boxes))
                 for j in range(i + 2, len(boxes))), default=np.inf)
    return obst, selfc
