"""The state check in compiled code: pinocchio forward kinematics and coal collision.

:class:`CompiledCheck` holds one pinocchio model of a DH arm (a revolute z joint per DH
row, the DH offsets as joint placements) with every checked geometry on its body and the
obstacles on the world, and answers one state with one call into pinocchio
(forward kinematics, geometry placements, coal's broadphase, and the narrowphase of
the candidate pairs, each pair with its own margin).

Two pinocchio/coal answers bracket the exact one: the pair margins raised by ``band``
(no contact: every pair clears its margin) and lowered by ``band`` (contact: some pair
is inside its margin).  A state between the two (some pair within ``band`` of its
margin) is *ambiguous* and left to the reference (python-fcl, :mod:`engine.motion.validity`),
so the answer is python-fcl's wherever it matters, and coal's numerical tolerance
(GJK, ~1e-6 m) never decides a state.
"""
from __future__ import annotations

from typing import Sequence

import numpy as np

from modsynth.engine.synthesis.kinematics import dh_transform

VALID, INVALID, AMBIGUOUS = 1, 0, -1
BAND = 1e-5  # [m] pairs closer than this to their margin go to the reference
NAIVE_UP_TO = 40  # geometries (parts + obstacles) up to which the broadphase tests all AABB pairs


def available() -> bool:
    """Whether pinocchio (with coal) can be imported."""
    try:
        import coal  # noqa: F401
        import pinocchio  # noqa: F401
    except ImportError:
        return False
    return True


def coal_shape(shape: tuple):
    """The coal geometry of a ("box", (sx, sy, sz)), ("cylinder", (radius, length)),
    ("sphere", (radius,)) [m] or ("mesh", (vertices (V, 3) [m], faces (F, 3))) shape."""
    import coal

    kind, dims = shape
    if kind == "box":
        return coal.Box(*(float(x) for x in dims))
    if kind == "cylinder":
        return coal.Cylinder(float(dims[0]), float(dims[1]))
    if kind == "sphere":
        return coal.Sphere(float(dims[0]))
    if kind == "mesh":
        verts, faces = (np.asarray(v) for v in dims)
        m = coal.BVHModelOBBRSS()
        m.beginModel(len(faces), len(verts))
        m.addVertices(np.asarray(verts, dtype=float))
        m.addTriangles(np.asarray(faces, dtype=int))
        m.endModel()
        return m
    raise ValueError(f"shape kind must be box, cylinder, sphere or mesh, got {kind!r}")


def dh_model(dh: np.ndarray, base: np.ndarray):
    """(pinocchio Model, fixed (n, 4, 4)) of a DH arm: joint i a revolute z joint whose
    frame is link i's (frame i-1 turned by theta_i), placed at the base (i = 1) or at
    ``fixed[i - 2]`` = Tz(d) Tx(a) Rx(alpha) of row i-1 in joint i-1's frame."""
    import pinocchio as pin

    dh = np.asarray(dh, dtype=float)
    n = len(dh)
    fixed = dh_transform(dh[:, 0], dh[:, 1], dh[:, 2], np.zeros(n))
    model = pin.Model()
    joint = 0
    for i in range(n):
        place = np.asarray(base, dtype=float) if i == 0 else fixed[i - 1]
        joint = model.addJoint(joint, pin.JointModelRZ(), pin.SE3(place), f"joint_{i + 1}")
    return model, fixed


def mount(body: int, n: int, base: np.ndarray, fixed: np.ndarray) -> tuple[int, np.ndarray]:
    """(pinocchio joint of :func:`dh_model`, placement (4, 4) of body ``body``'s frame in
    that joint's frame): body 0 the base frame, 1..n link i, n + 1 (and beyond) frame n."""
    if body == 0:
        return 0, np.asarray(base, dtype=float)
    if body <= n:
        return body, np.eye(4)
    return n, fixed[n - 1]


class CompiledCheck:
    """One arm in one scene, checked by pinocchio + coal.

    dh : (n, 3) (a [m], alpha [rad], d [m]).  base : (4, 4).
    parts : [(body, shape, pose (4, 4) in the body frame)]: body 0 the base frame, i in
        1..n link i (frame i-1 turned by theta_i), n + 1 the tool frame (frame n).
    obstacles : [(shape, pose (4, 4) world)].
    pairs : [(i, j, margin [m])]: i, j index ``parts`` then ``obstacles``
        (``len(parts) + k`` is obstacle k); the pair is clear when its distance >= margin.
    """

    def __init__(self, dh: np.ndarray, base: np.ndarray, parts: Sequence[tuple], obstacles: Sequence[tuple],
                 pairs: Sequence[tuple[int, int, float]], band: float = BAND):
        import pinocchio as pin

        n = len(dh)
        self.model, fixed = dh_model(dh, base)
        self.data = self.model.createData()
        gm = pin.GeometryModel()
        for k, (body, shape, pose) in enumerate(parts):
            j, place = mount(body, n, np.asarray(base, dtype=float), fixed)
            gm.addGeometryObject(pin.GeometryObject(f"part_{k}", j, pin.SE3(place @ pose), coal_shape(shape)))
        for k, (shape, pose) in enumerate(obstacles):
            gm.addGeometryObject(pin.GeometryObject(f"obstacle_{k}", 0, pin.SE3(np.asarray(pose, float)),
                                                    coal_shape(shape)))
        size = len(parts) + len(obstacles)
        margins = np.zeros((size, size))
        for i, j, m in pairs:
            gm.addCollisionPair(pin.CollisionPair(int(i), int(j)))
            margins[i, j] = margins[j, i] = m
        self.geometry = gm
        # few objects: test every AABB pair (no tree to maintain; fastest by bench/planning.py),
        # many: sweep and prune
        manager = pin.BroadPhaseManager_NaiveCollisionManager if size <= NAIVE_UP_TO \
            else pin.BroadPhaseManager_SSaPCollisionManager
        self.managers = []
        for shift in (band, -band):  # first: margins + band (clear), then margins - band (hit)
            gd = pin.GeometryData(gm)
            gd.setSecurityMargins(gm, margins + shift, True, True)
            for req in gd.collisionRequests:
                req.break_distance = 0.0
            self.managers.append((gd, manager(self.model, gm, gd)))
        self._pin = pin
        self.pairs = len(pairs)

    def classify(self, q) -> int:
        """:data:`VALID`, :data:`INVALID` or :data:`AMBIGUOUS` for joint values q (n,) [rad]."""
        if self.pairs == 0:
            return VALID
        q = np.asarray(q, dtype=float)
        cc = self._pin.computeCollisions
        if not cc(self.model, self.data, self.managers[0][1], q, True):
            return VALID
        if cc(self.model, self.data, self.managers[1][1], q, True):
            return INVALID
        return AMBIGUOUS

    def placements(self, q) -> np.ndarray:
        """World poses (parts + obstacles, 4, 4) of every geometry at q (n,) [rad]."""
        gd = self.managers[0][0]
        self._pin.updateGeometryPlacements(self.model, self.data, self.geometry, gd, np.asarray(q, dtype=float))
        return np.array([m.homogeneous for m in gd.oMg])
