"""Clearance between the link model and the obstacles, and between links.

Two levels, both signed (negative = penetration depth) and in m:

* Fast, differentiable, conservative (for the optimizer): each link box is replaced
  by the capsule that circumscribes it (radius ``link_width / sqrt(2)``, the box's
  half diagonal), so a capsule clearance never exceeds the box clearance.  Box
  obstacles are handled in closed form (the exact minimum of the box's signed
  distance along the segment, vectorized over every segment-box pair); mesh
  obstacles through python-fcl.  Each distance comes with the witness point on the
  segment (parameter t) and the unit normal, which give exact gradients.
* Exact (for acceptance): python-fcl boxes of square section ``link_width``.
"""
from __future__ import annotations

import math

from dataclasses import dataclass, field

import fcl
import numpy as np

from modsynth.engine.spec import BoxObstacle, TaskSpec
from modsynth.engine.synthesis.kinematics import pose_matrix
from modsynth.engine.synthesis.link_model import Segments, self_pairs

@dataclass
class Scene:
    """Obstacles of a task, prepared once.

    box_R : (B, 3, 3), box_c : (B, 3) [m], box_half : (B, 3) [m] for box obstacles.
    meshes : FCL objects of the other obstacles (meshes, cylinders, spheres), in spec
    order.  fcl_objects : every obstacle as an FCL object (boxes as fcl.Box) for the
    exact check, in spec order.
    """

    box_R: np.ndarray
    box_c: np.ndarray
    box_half: np.ndarray
    meshes: list = field(default_factory=list)
    fcl_objects: list = field(default_factory=list)
    names: list = field(default_factory=list)
    shapes: list = field(default_factory=list)  # per obstacle: obstacle_shape()
    poses: list = field(default_factory=list)  # per obstacle (4, 4) world pose

    @property
    def count(self) -> int:
        return len(self.box_c) + len(self.meshes)


def obstacle_shape(ob) -> tuple:
    """The shape tuple of a spec obstacle: ("box", (sx, sy, sz)), ("mesh", (vertices,
    faces)), ("cylinder", (radius, length)) or ("sphere", (radius,)) [m]."""
    if ob.type == "box":
        return ("box", tuple(ob.size))
    if ob.type == "mesh":
        return ("mesh", (ob.vertices, ob.faces))
    if ob.type == "cylinder":
        return ("cylinder", (ob.radius, ob.length))
    if ob.type == "sphere":
        return ("sphere", (ob.radius,))
    raise ValueError(f"obstacle type must be box, mesh, cylinder or sphere, got {ob.type!r}")


def build_scene(spec: TaskSpec) -> Scene:
    """Prepare the spec's obstacles (world frame) for distance queries.

    Boxes get the closed-form path; meshes, cylinders and spheres (FCL primitives) are
    queried through python-fcl (``Scene.meshes``)."""
    Rs, cs, hs, meshes, objs, names, shapes, poses = [], [], [], [], [], [], [], []
    for k, ob in enumerate(spec.obstacles):
        T = pose_matrix(ob.position, ob.rpy)
        tf = fcl.Transform(T[:3, :3], T[:3, 3])
        shape = obstacle_shape(ob)
        obj = fcl.CollisionObject(shape_geometry(shape), tf)
        if isinstance(ob, BoxObstacle):
            Rs.append(T[:3, :3])
            cs.append(T[:3, 3])
            hs.append(np.asarray(ob.size) / 2.0)
        else:
            meshes.append(obj)
        objs.append(obj)
        names.append(ob.name or f"obstacle {k}")
        shapes.append(shape)
        poses.append(T)
    return Scene(
        box_R=np.array(Rs).reshape(-1, 3, 3),
        box_c=np.array(cs).reshape(-1, 3),
        box_half=np.array(hs).reshape(-1, 3),
        meshes=meshes,
        fcl_objects=objs,
        names=names,
        shapes=shapes,
        poses=poses,
    )


def _box_sdf(p: np.ndarray, half: np.ndarray) -> np.ndarray:
    """Signed distance of points p (..., 3), in box frames, to boxes of half extents (..., 3)."""
    q = np.abs(p) - half
    m = np.maximum(q, 0.0)
    return np.sqrt(np.sum(m * m, -1)) + np.minimum(q.max(axis=-1), 0.0)


def _box_normal(p: np.ndarray, half: np.ndarray) -> np.ndarray:
    """Unit gradient of the box signed distance at points p (..., 3), box frame."""
    q = np.abs(p) - half
    sgn = np.where(p < 0, -1.0, 1.0)
    out = np.maximum(q, 0.0) * sgn
    nrm = np.linalg.norm(out, axis=-1, keepdims=True)
    inside = np.zeros_like(p)
    k = np.argmax(q, axis=-1)[..., None]
    np.put_along_axis(inside, k, np.take_along_axis(sgn, k, -1), axis=-1)
    return np.where(nrm > 1e-12, out / np.maximum(nrm, 1e-300), inside)


def segment_box_distances(p0: np.ndarray, p1: np.ndarray, scene: Scene, cutoff: float = 0.1):
    """Signed distance of segments to every box obstacle.

    The box's signed distance along a segment is a convex function of t in [0, 1],
    piecewise quadratic outside the box and piecewise linear inside; its minimum is found
    exactly by :func:`segment_box_min`.  Pairs whose cheap lower bound (distance to the box
    center minus the box's half diagonal) exceeds ``cutoff`` [m] report that lower bound
    instead: such a pair is far from any constraint, and the bound is conservative.

    p0, p1 : (K, 3) [m] segment endpoints.  Returns (dist (K, B) [m], t (K, B) in [0, 1],
    normal (K, B, 3) unit world vectors pointing from the box to the segment).
    """
    B = len(scene.box_c)
    K = len(p0)
    if B == 0:
        return np.zeros((K, 0)), np.zeros((K, 0)), np.zeros((K, 0, 3))
    RT = np.swapaxes(scene.box_R, 1, 2)  # (B, 3, 3) world -> box
    a = np.einsum("bij,kbj->kbi", RT, p0[:, None, :] - scene.box_c[None])
    u = np.einsum("bij,kj->kbi", RT, p1 - p0)
    half = np.broadcast_to(scene.box_half[None], a.shape)
    uu = np.maximum(np.sum(u * u, -1), 1e-18)
    t = np.clip(-np.sum(a * u, -1) / uu, 0.0, 1.0)
    pc = a + t[..., None] * u
    rc = np.sqrt(np.sum(pc * pc, -1))
    dist = rc - np.sqrt(np.sum(half * half, -1))
    n_box = pc / np.maximum(rc, 1e-12)[..., None]
    near = dist < cutoff
    if near.any():
        an, un, hn = a[near], u[near], half[near]
        dn, tn = segment_box_min(an, un, hn)
        dist[near], t[near], n_box[near] = dn, tn, _box_normal(an + tn[:, None] * un, hn)
    normal = np.einsum("bij,kbj->kbi", scene.box_R, n_box)
    return dist, t, normal


#: the sign pairs (s_i, s_j) and coordinate pairs (i, j) of the kinks inside a box
_SIGNS = np.array([[1, 1], [1, -1], [-1, 1], [-1, -1]], dtype=float)
_PAIRS = np.array([[0, 1], [0, 2], [1, 2]])


def segment_box_min(a: np.ndarray, u: np.ndarray, half: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The minimum over t in [0, 1] of the box signed distance at a + t u, exactly.

    Outside the box the squared distance is sum_i max(|a_i + t u_i| - h_i, 0)^2, a convex
    piecewise quadratic with knots where a coordinate crosses +-h_i: the minimum is a knot,
    an end or the stationary point of a piece (clipped to it).  Inside, the signed distance
    max_i(|a_i + t u_i| - h_i) is convex piecewise linear: its minimum is an end, a zero
    crossing of a coordinate or a point where two terms are equal.  Every such candidate
    is evaluated (one vectorized call) and the least taken; no iteration.

    a, u, half : (Q, 3) in box frames [m].  Returns (dist (Q,) [m], t (Q,)).
    """
    Q = len(a)
    i, j = _PAIRS[:, 0], _PAIRS[:, 1]
    si, sj = _SIGNS[:, 0][None, :, None], _SIGNS[:, 1][None, :, None]  # (1, 4, 1)
    with np.errstate(divide="ignore", invalid="ignore"):
        knots = np.concatenate([np.zeros((Q, 1)), np.ones((Q, 1)),
                                (half - a) / u, (-half - a) / u, -a / u], axis=1)  # (Q, 11)
        equal = ((half[:, None, i] - half[:, None, j] - si * a[:, None, i] + sj * a[:, None, j])
                 / (si * u[:, None, i] - sj * u[:, None, j])).reshape(Q, -1)  # (Q, 12)
    knots = np.where(np.isfinite(knots), np.clip(knots, 0.0, 1.0), 0.0)
    knots.sort(axis=1)
    lo, hi = knots[:, :-1], knots[:, 1:]
    mid = 0.5 * (lo + hi)
    p = a[:, None] + mid[..., None] * u[:, None]  # (Q, 10, 3): one point per piece
    out = np.abs(p) > half[:, None]  # the coordinates outside the slab on that piece
    uu = np.sum(out * u[:, None] ** 2, -1)
    with np.errstate(divide="ignore", invalid="ignore"):
        ts = np.sum(out * u[:, None] * (np.sign(p) * half[:, None] - a[:, None]), -1) / uu
    ts = np.where(uu > 1e-300, np.clip(ts, lo, hi), mid)
    equal = np.where(np.isfinite(equal), np.clip(equal, 0.0, 1.0), 0.0)
    cand = np.concatenate([knots, ts, equal], axis=1)
    vals = _box_sdf(a[:, None] + cand[..., None] * u[:, None], half[:, None])
    k = np.argmin(vals, axis=1)
    rows = np.arange(Q)
    return vals[rows, k], cand[rows, k]


def segment_mesh_distances(p0: np.ndarray, p1: np.ndarray, radius: float, scene: Scene):
    """Signed capsule clearance to every mesh obstacle via python-fcl.

    p0, p1 : (K, 3) [m].  Returns (dist (K, M) [m] already net of ``radius``,
    t (K, M), normal (K, M, 3) from the mesh to the segment).
    """
    M = len(scene.meshes)
    K = len(p0)
    dist = np.zeros((K, M))
    t = np.zeros((K, M))
    normal = np.zeros((K, M, 3))
    if M == 0:
        return dist, t, normal
    for k in range(K):
        obj = capsule_object(p0[k], p1[k], radius)
        d = p1[k] - p0[k]
        L2 = max(float(d @ d), 1e-18)
        for m, mesh in enumerate(scene.meshes):
            dist[k, m], w_link, nrm = fcl_signed(obj, mesh)
            t[k, m] = min(max(float((w_link - p0[k]) @ d) / L2, 0.0), 1.0)
            normal[k, m] = nrm
    return dist, t, normal


def capsule_object(p0: np.ndarray, p1: np.ndarray, radius: float) -> fcl.CollisionObject:
    """An FCL capsule of ``radius`` [m] around segment p0-p1 (a sphere if degenerate)."""
    (ax, ay, az), (bx, by, bz) = p0.tolist(), p1.tolist()
    dx, dy, dz = bx - ax, by - ay, bz - az
    L = math.sqrt(dx * dx + dy * dy + dz * dz)
    c = np.array([0.5 * (ax + bx), 0.5 * (ay + by), 0.5 * (az + bz)])
    if L < 1e-9:
        return fcl.CollisionObject(fcl.Sphere(radius), fcl.Transform(np.eye(3), c))
    return fcl.CollisionObject(fcl.Capsule(radius, L), fcl.Transform(_frame_z(dx / L, dy / L, dz / L), c))


def _frame_z(zx: float, zy: float, zz: float) -> np.ndarray:
    """A rotation (3, 3) whose third column is the unit vector (zx, zy, zz).

    Scalar arithmetic: this runs once per segment and mesh evaluation, where numpy's
    ``cross`` on 3-vectors costs tens of microseconds.
    """
    hx, hy = (1.0, 0.0) if abs(zx) < 0.9 else (0.0, 1.0)  # h = (hx, hy, 0), not parallel to z
    x0, x1, x2 = hy * zz, -hx * zz, hx * zy - hy * zx  # h x z
    n = math.sqrt(x0 * x0 + x1 * x1 + x2 * x2)
    x0, x1, x2 = x0 / n, x1 / n, x2 / n
    y0, y1, y2 = zy * x2 - zz * x1, zz * x0 - zx * x2, zx * x1 - zy * x0  # z x x
    return np.array([[x0, y0, zx], [x1, y1, zy], [x2, y2, zz]])


def shape_geometry(shape: tuple, grow: float = 0.0):
    """The FCL shape of a part, attachment or obstacle shape, grown by ``grow`` [m] on
    every side (primitives only; a mesh cannot grow).

    shape : ("cylinder", (radius, length)), ("box", (sx, sy, sz)), ("sphere", (radius,))
    [m] or ("mesh", (vertices (V, 3) [m], faces (F, 3))).
    """
    kind, dims = shape
    if kind == "cylinder":
        return fcl.Cylinder(float(dims[0]) + grow, float(dims[1]) + 2 * grow)
    if kind == "box":
        return fcl.Box(*(float(x) + 2 * grow for x in dims))
    if kind == "sphere":
        return fcl.Sphere(float(dims[0]) + grow)
    if kind == "mesh" and grow == 0.0:
        m = fcl.BVHModel()
        m.beginModel(len(dims[0]), len(dims[1]))
        m.addSubModel(np.asarray(dims[0], dtype=float), np.asarray(dims[1], dtype=np.int32))
        m.endModel()
        return m
    raise ValueError(f"shape kind must be cylinder, box, sphere or (not grown) mesh, got {kind!r}")


#: one request serves every query (it is read, never written): 30 % of a query's time was
#: making it and converting its answer (CoBRA PTP_2's mesh: 73 -> 52 us a query)
_DISTANCE_REQUEST = fcl.DistanceRequest(enable_nearest_points=True, enable_signed_distance=False)


def fcl_signed(o1, o2):
    """Signed distance [m] between FCL objects, the witness point on o1 and the unit
    normal along which the distance grows when o1 moves.

    A mesh is a surface, as in FCL and MoveIt: an arm whose base is outside a closed
    mesh cannot put a link inside it without a segment crossing the surface (a
    collision); a closed mesh around the base is an enclosure.  A crossing reports the
    contacts' penetration depth, which for meshes is only a lower bound.

    The distance query is unsigned: FCL's signed distance runs libccd's EPA, which
    aborts the process (an uncaught C++ logic_error) on some shallow capsule-sphere
    penetrations; the collide query's contacts give the depth instead.
    """
    res = fcl.DistanceResult()
    d = fcl.distance(o1, o2, _DISTANCE_REQUEST, res)
    if d > 0:
        p1, p2 = (np.asarray(p) for p in res.nearest_points)  # numpy arrays already: no copy
        n = p1 - p2
        nn = math.sqrt(n.dot(n))  # np.linalg.norm's own arithmetic, without its overhead
        return d, p1, (n / nn if nn > 1e-12 else np.array([0.0, 0.0, 1.0]))
    creq = fcl.CollisionRequest(num_max_contacts=64, enable_contact=True)
    cres = fcl.CollisionResult()
    fcl.collide(o1, o2, creq, cres)
    if not cres.contacts:  # touching
        return 0.0, np.asarray(res.nearest_points[0]), np.array([0.0, 0.0, 1.0])
    c = max(cres.contacts, key=lambda c: c.penetration_depth)
    return -float(c.penetration_depth), np.asarray(c.pos), -np.asarray(c.normal)


def link_box(seg: Segments, j: int, s: int, width: float) -> fcl.CollisionObject:
    """The exact FCL box of segment s at configuration j."""
    box = fcl.Box(width, width, float(seg.length[s]))
    return fcl.CollisionObject(box, fcl.Transform(seg.rot[j, s], seg.center()[j, s]))


def exact_clearances(seg: Segments, width: float, scene: Scene) -> tuple[np.ndarray, np.ndarray]:
    """Exact box clearances of the link model [m].

    Returns (obstacle (N, 2n, O), self (N, P)) where O is the number of obstacles (spec
    order) and P the number of pairs of :func:`engine.synthesis.link_model.self_pairs`;
    degenerate segments get +inf obstacle clearance.
    """
    N, S = seg.start.shape[:2]
    pairs = self_pairs(seg.length)
    obst = np.full((N, S, len(scene.fcl_objects)), np.inf)
    selfc = np.full((N, len(pairs)), np.inf)
    for j in range(N):
        boxes = {s: link_box(seg, j, s, width) for s in np.flatnonzero(seg.solid)}
        for s, b in boxes.items():
            for o, ob in enumerate(scene.fcl_objects):
                obst[j, s, o] = fcl_signed(b, ob)[0]
        for p, (s1, s2) in enumerate(pairs):
            selfc[j, p] = fcl_signed(boxes[s1], boxes[s2])[0]
    return obst, selfc


def segment_segment(p0, p1, q0, q1):
    """Closest points between segments p0-p1 and q0-q1, vectorized.

    All inputs (..., 3) [m].  Returns (dist (...), s (...), t (...), normal (..., 3)) with the
    closest points p0 + s (p1 - p0) and q0 + t (q1 - q0); normal points from q to p.
    """
    d1 = p1 - p0
    d2 = q1 - q0
    r = p0 - q0
    a = np.einsum("...i,...i", d1, d1)
    e = np.einsum("...i,...i", d2, d2)
    f = np.einsum("...i,...i", d2, r)
    c = np.einsum("...i,...i", d1, r)
    b = np.einsum("...i,...i", d1, d2)
    eps = 1e-18
    denom = a * e - b * b
    s = np.where(denom > eps, np.clip((b * f - c * e) / np.maximum(denom, eps), 0, 1), 0.0)
    s = np.where(a > eps, s, 0.0)
    t = np.where(e > eps, (b * s + f) / np.maximum(e, eps), 0.0)
    # clamp t and recompute s
    t_c = np.clip(t, 0.0, 1.0)
    s_new = np.where(a > eps, np.clip((t_c * b - c) / np.maximum(a, eps), 0, 1), 0.0)
    s = np.where((t < 0) | (t > 1), s_new, s)
    t = t_c
    cp = p0 + s[..., None] * d1
    cq = q0 + t[..., None] * d2
    diff = cp - cq
    dist = np.linalg.norm(diff, axis=-1)
    normal = diff / np.maximum(dist, 1e-12)[..., None]
    return dist, s, t, normal
