"""State validity of a DH arm with FCL: obstacle and self clearance >= the safety margin.

The geometry is the synthesis link model (:mod:`engine.synthesis.link_model`): one box of square
section ``link_width`` per non-degenerate segment, obstacles from
:func:`engine.synthesis.collision.build_scene`.  A state is valid when every link box clears every
obstacle by at least ``margin`` [m] and every self pair of
:func:`engine.synthesis.link_model.self_pairs` clears by at least ``margin``.  Optional
attachments (joint-module cylinders, the tool flange) are checked against the obstacles
with the same margin, and the body pairs given as ``body_pairs`` (an SRDF's enabled
pairs) must not touch: the attachments of one body against the boxes and attachments of
the other (MoveIt's self-collision test, no padding).

Speed: by default (``backend="auto"`` with pinocchio installed) one state is one call
into compiled code, :class:`engine.motion.validity_pin.CompiledCheck` (pinocchio FK + coal
broadphase and narrowphase over the same geometry and pairs, each pair with its margin);
the few states with a pair within 10 um of its margin, where coal's tolerance could
decide, go to the python-fcl reference below, which stays the checked reference
(``backend="fcl"``; tests/test_validity.py holds the two to the same answers).

The python-fcl reference: the FCL objects are built once and only their transforms
change.  Each check is a broadphase collide (``fcl.DynamicAABBTreeCollisionManager``) of boxes inflated by the
margin -- the inflated box contains the box's margin neighbourhood, so no contact proves
the clearance -- and only the pairs whose inflated boxes touch get an exact
``fcl.distance``.  Forward kinematics and box poses are computed in one numpy batch for
many states (:meth:`StateValidator.check_many`).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Optional, Sequence

import fcl
import numpy as np

from modsynth.engine.synthesis.collision import Scene, exact_clearances, fcl_signed, shape_geometry
from modsynth.engine.synthesis.kinematics import forward_kinematics
from modsynth.engine.synthesis.link_model import segments, self_pairs
from modsynth.engine.modules.mass_model import bodies_from_frames
from modsynth.engine.motion import validity_pin


@dataclass
class Clearance:
    """Exact clearances [m] of one state: the smallest to obstacles and to itself."""

    obstacle: float
    obstacle_name: Optional[str]
    link: Optional[int]
    self_: float
    part: Optional[str] = None  # an attachment, when it is the closest to an obstacle
    contact: Optional[str] = None  # two bodies whose module geometry touches (body_pairs)

    def describe(self, margin: float) -> str:
        """A sentence naming what violates the margin (or that nothing does)."""
        parts = []
        if self.obstacle < margin:
            what = self.part if self.part is not None else f"link segment {self.link}"
            parts.append(f"{what} is {self.obstacle * 1e3:.1f} mm from "
                         f"{self.obstacle_name} (margin {margin * 1e3:.1f} mm)")
        if self.self_ < margin:
            parts.append(f"self clearance {self.self_ * 1e3:.1f} mm < margin {margin * 1e3:.1f} mm")
        if self.contact is not None:
            parts.append(f"self collision of the module geometry: {self.contact}")
        return "; ".join(parts) if parts else "clear"


@dataclass(frozen=True)
class Attachment:
    """Extra geometry carried by a body of the arm (e.g. a joint module's actuator).

    body : 0 the base frame, i in 1..n link i's frame (frame i-1 turned by theta_i, the
    URDF ``link_i``), n + 1 the tool frame.  shape : ("cylinder", (radius, length)) or
    ("box", (sx, sy, sz)) [m].  pose : (4, 4) in the body frame.  Attachments are checked
    against the obstacles, and for contact with the bodies of the validator's
    ``body_pairs`` (they touch their neighbours by construction, so those pairs exclude them).
    """

    name: str
    body: int
    shape: tuple
    pose: np.ndarray

    def geometry(self, grow: float = 0.0):
        """The FCL shape grown by ``grow`` [m] on every side."""
        try:
            return shape_geometry(self.shape, grow)
        except ValueError as e:
            raise ValueError(f"attachment {self.name!r}: {e}") from None


def _near(culls: list[tuple[int, int, float]], cen) -> list[tuple[int, int]]:
    """The id pairs of ``culls`` [(g, h, reach^2 [m^2])] whose centers ``cen[id]`` (3,) [m]
    are within reach: the bounding-sphere cull before any FCL call.  Plain Python: the
    pair lists are short and numpy's per-call overhead would dominate."""
    out = []
    for g, h, r2 in culls:
        (ax, ay, az), (bx, by, bz) = cen[g].tolist(), cen[h].tolist()
        if (ax - bx) ** 2 + (ay - by) ** 2 + (az - bz) ** 2 <= r2:
            out.append((g, h))
    return out


def _lin(a: float, u: tuple, b: float, v: tuple) -> tuple:
    """a u + b v for 3-vectors given as float triples."""
    return (a * u[0] + b * v[0], a * u[1] + b * v[1], a * u[2] + b * v[2])


class StateValidator:
    """Reusable FCL validity checker of one arm in one scene.

    dh : (n, 3) DH table (a [m], alpha [rad], d [m]).  base : (4, 4) base pose.
    link_width [m], scene : obstacles, margin [m] (the safety margin delta).
    obstacle_names : names in spec order (``scene.fcl_objects`` order), for reasons.
    attachments : extra bodies' geometry (module actuators, the tool flange), checked
    against the obstacles with the same margin; their ids follow the 2n segments.
    body_pairs : body pairs (0 base, i link_i, n + 1 tool) whose geometry (their link
    boxes and attachments) must not touch: the pairs an SRDF leaves enabled
    (:func:`engine.export.srdf.checked_body_pairs`).  This is MoveIt's self-collision
    test (contact, no padding) for the pairs with an attachment; link box pairs already
    keep the margin.  ``checks`` counts the states checked so far.
    backend : "auto" (compiled pinocchio + coal where installed, else python-fcl) or
    "fcl" (the python-fcl reference only); ``compiled`` is the compiled check or None.
    """

    def __init__(self, dh: np.ndarray, base: np.ndarray, link_width: float, scene: Scene, margin: float,
                 obstacle_names: Optional[list[str]] = None, attachments: Sequence[Attachment] = (),
                 body_pairs: Sequence[tuple[int, int]] = (), backend: str = "auto"):
        if backend not in ("auto", "fcl"):
            raise ValueError(f"backend must be 'auto' or 'fcl', got {backend!r}")
        self.dh = np.asarray(dh, dtype=float)
        if self.dh.ndim != 2 or self.dh.shape[1] != 3:
            raise ValueError(f"dh must have shape (n, 3), got {self.dh.shape}")
        self.base = np.asarray(base, dtype=float)
        self.width = float(link_width)
        self.scene = scene
        self.margin = float(margin)
        self.checks = 0
        n_obs = len(scene.fcl_objects)
        self.obstacle_names = list(obstacle_names or [f"obstacle {o}" for o in range(n_obs)])
        if len(self.obstacle_names) != n_obs:
            raise ValueError(f"obstacle_names has {len(self.obstacle_names)} names for {n_obs} obstacles")
        seg = segments(self.dh, forward_kinematics(self.dh, np.zeros((1, len(self.dh))), self.base))
        self.length = seg.length
        # the per-state fast path (pose_one) works on floats
        self._dh_rows = [(float(a), float(d), math.cos(al), math.sin(al)) for a, al, d in self.dh]
        self._base_cols = tuple(tuple(map(float, self.base[:3, k])) for k in range(3))
        self._base_o = tuple(map(float, self.base[:3, 3]))
        self.solid = np.flatnonzero(seg.solid)
        self._solid_set = set(int(k) for k in self.solid)
        self.pairs = self_pairs(seg.length)
        self.attachments = list(attachments)
        bad = [a.name for a in self.attachments if not 0 <= a.body <= len(self.dh) + 1]
        if bad:
            raise ValueError(f"attachments {bad}: body must be in 0..{len(self.dh) + 1}")
        self._att_ids = [2 * len(self.dh) + k for k in range(len(self.attachments))]
        self.bodies = [int(s) for s in self.solid] + self._att_ids  # everything checked against obstacles
        self._build_objects()
        self._build_module_pairs(body_pairs)
        use = backend == "auto" and validity_pin.available() and len(scene.shapes) == n_obs
        self.compiled = self._build_compiled() if use else None

    def _build_compiled(self) -> "validity_pin.CompiledCheck":
        """The compiled check of the same geometry: every checked body against every
        obstacle and the self pairs with the margin, the module pairs with contact."""
        n = len(self.dh)
        q0 = np.zeros((1, n))
        rot, cen = self.poses(q0)
        body_T = bodies_from_frames(forward_kinematics(self.dh, q0, self.base), q0)[0]
        parts, index = [], {}
        for g in self.bodies:
            W = np.eye(4)
            W[:3, :3], W[:3, 3] = rot[0, g], cen[0, g]
            b = self._owner(g)
            shape = ("box", (self.width, self.width, float(self.length[g]))) if g < 2 * n \
                else self.attachments[g - 2 * n].shape
            index[g] = len(parts)
            parts.append((b, shape, np.linalg.solve(body_T[b], W)))
        obstacles = list(zip(self.scene.shapes, self.scene.poses))
        pairs = [(index[g], len(parts) + o, self.margin) for g in self.bodies for o in range(len(obstacles))]
        pairs += [(index[int(g)], index[int(h)], self.margin) for g, h in self.pairs]
        pairs += [(index[int(g)], index[int(h)], 0.0) for g, h in self.module_pairs]
        return validity_pin.CompiledCheck(self.dh, self.base, parts, obstacles, pairs)

    def _owner(self, g: int) -> int:
        """Body (0 base, i link_i, n + 1 tool) of geometry id g: segment or attachment."""
        n2 = 2 * len(self.dh)
        return g // 2 + 1 if g < n2 else self.attachments[g - n2].body

    def _radius(self, g: int) -> float:
        """Bounding-sphere radius [m] of geometry id g about its center."""
        n2 = 2 * len(self.dh)
        if g < n2:
            return float(self._seg_radius[g])
        kind, dims = self.attachments[g - n2].shape
        return float(np.hypot(dims[0], dims[1] / 2)) if kind == "cylinder" else 0.5 * float(np.linalg.norm(dims))

    def _build_module_pairs(self, body_pairs: Sequence[tuple[int, int]]) -> None:
        """Geometry id pairs (P, 2) of the body pairs to keep apart, with an attachment in each."""
        want = {frozenset(map(int, p)) for p in body_pairs}
        atts = set(self._att_ids)
        ids = [(g, h) for i, g in enumerate(self.bodies) for h in self.bodies[i + 1:]
               if (g in atts or h in atts) and frozenset((self._owner(g), self._owner(h))) in want]
        self.module_pairs = np.array(ids, dtype=int).reshape(-1, 2)
        reach = np.array([self._radius(g) + self._radius(h) for g, h in ids])
        self._module_culls = [(int(g), int(h), float(r * r)) for (g, h), r in zip(ids, reach)]

    def _build_objects(self) -> None:
        w, m = self.width, self.margin
        self.exact = {}
        self.fat = {}  # inflated by the margin: for obstacles
        self.half_fat = {}  # inflated by margin / 2: for self pairs
        for s in self.solid:
            L = float(self.length[s])
            self.exact[s] = fcl.CollisionObject(fcl.Box(w, w, L))
            self.fat[s] = fcl.CollisionObject(fcl.Box(w + 2 * m, w + 2 * m, L + 2 * m))
            self.half_fat[s] = fcl.CollisionObject(fcl.Box(w + m, w + m, L + m))
        for k, att in zip(self._att_ids, self.attachments):
            self.exact[k] = fcl.CollisionObject(att.geometry())
            self.fat[k] = fcl.CollisionObject(att.geometry(m))
        # pairs whose bounding spheres (plus the margin) are apart cannot violate it
        radius = self._seg_radius = np.sqrt((self.length / 2) ** 2 + w * w / 2)  # (2n,) [m]
        reach = radius[self.pairs[:, 0]] + radius[self.pairs[:, 1]] + m if len(self.pairs) else np.zeros(0)
        self._pair_culls = [(int(g), int(h), float(r * r)) for (g, h), r in zip(self.pairs, reach)]
        self.obstacles = fcl.DynamicAABBTreeCollisionManager()
        self.obstacles.registerObjects(list(self.scene.fcl_objects))
        self.obstacles.setup()
        self.links = fcl.DynamicAABBTreeCollisionManager()
        self.links.registerObjects([self.fat[s] for s in self.bodies])
        self.links.setup()
        self._req = fcl.CollisionRequest(num_max_contacts=1, enable_contact=False)
        self._dreq = fcl.DistanceRequest()

    def poses(self, Q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Rotations (N, 2n + K, 3, 3) and centers (N, 2n + K, 3) [m] at joint values Q (N, n).

        The 2n link-model boxes, then the K attachments.
        """
        frames = forward_kinematics(self.dh, Q, self.base)
        seg = segments(self.dh, frames)
        if not self.attachments:
            return seg.rot, seg.center()
        bodies = bodies_from_frames(frames, Q)
        P = np.array([a.pose for a in self.attachments])
        W = bodies[:, [a.body for a in self.attachments]] @ P  # (N, K, 4, 4)
        return (np.concatenate([seg.rot, W[..., :3, :3]], axis=1),
                np.concatenate([seg.center(), W[..., :3, 3]], axis=1))

    def pose_one(self, q) -> tuple[list, list]:
        """Box rotations and centers [m] of one state q (n,) [rad], per segment (2n lists).

        The same numbers as :meth:`poses` without numpy's per-call overhead (this is the
        planner's per-state callback): frames as float column triples, and only the
        solid segments become (3, 3) / (3,) arrays (None for degenerate ones).
        """
        n = len(self.dh)
        rot: list = [None] * (2 * n + len(self.attachments))
        cen: list = [None] * (2 * n + len(self.attachments))
        (x, y, z), o = self._base_cols, self._base_o
        frames = [(x, y, z, o)]  # body frames: base, link_1..link_n, tool
        for i in range(n):
            a, d, ca, sa = self._dh_rows[i]
            c, s = math.cos(q[i]), math.sin(q[i])
            x, ay = _lin(c, x, s, y), _lin(-s, x, c, y)  # R_{i-1} Rz(theta) = (x, ay, z)
            frames.append((x, ay, z, o))
            mid = _lin(1.0, o, d, z)
            o_i = _lin(1.0, mid, a, x)
            if 2 * i in self._solid_set:  # d-segment: axes (x_i, z_{i-1} x x_i, z_{i-1})
                rot[2 * i] = np.array((x, ay, z)).T
                cen[2 * i] = np.array(_lin(0.5, o, 0.5, mid))
            y, z = _lin(ca, ay, sa, z), _lin(-sa, ay, ca, z)  # R_i = R_{i-1} Rz Rx(alpha)
            if 2 * i + 1 in self._solid_set:  # a-segment: axes (y_i, z_i, x_i)
                rot[2 * i + 1] = np.array((y, z, x)).T
                cen[2 * i + 1] = np.array(_lin(0.5, mid, 0.5, o_i))
            o = o_i
        frames.append((x, y, z, o))
        for k, att in zip(self._att_ids, self.attachments):
            bx, by, bz, bo = frames[att.body]
            R = np.array((bx, by, bz)).T
            rot[k] = R @ att.pose[:3, :3]
            cen[k] = R @ att.pose[:3, 3] + bo
        return rot, cen

    def is_valid(self, q) -> bool:
        """Whether joint values q (n,) [rad] clear obstacles and self by the margin."""
        if self.compiled is not None:
            c = self.compiled.classify(q)
            if c != validity_pin.AMBIGUOUS:
                self.checks += 1
                return c == validity_pin.VALID
        rot, cen = self.pose_one(q)
        return self._valid_at(rot, cen)

    def check_many(self, Q: np.ndarray) -> np.ndarray:
        """Validity (N,) bool of joint values Q (N, n) [rad], kinematics in one batch."""
        Q = np.atleast_2d(np.asarray(Q, dtype=float))
        if Q.shape[1] != len(self.dh):
            raise ValueError(f"Q must have shape (N, {len(self.dh)}), got {Q.shape}")
        if self.compiled is not None:
            return np.array([self.is_valid(q) for q in Q], dtype=bool)
        rot, cen = self.poses(Q)
        return np.array([self._valid_at(rot[j], cen[j]) for j in range(len(Q))], dtype=bool)

    def first_invalid(self, Q: np.ndarray) -> int:
        """Index of the first invalid row of Q (N, n), or -1 when all are valid."""
        Q = np.atleast_2d(np.asarray(Q, dtype=float))
        if self.compiled is not None:
            return next((j for j, q in enumerate(Q) if not self.is_valid(q)), -1)
        rot, cen = self.poses(Q)
        for j in range(len(Q)):
            if not self._valid_at(rot[j], cen[j]):
                return j
        return -1

    def _valid_at(self, rot: np.ndarray, cen: np.ndarray) -> bool:
        self.checks += 1
        tfs = {s: fcl.Transform(rot[s], cen[s]) for s in self.bodies}
        for s, tf in tfs.items():
            self.fat[s].setTransform(tf)
        self.links.update()
        if len(self.scene.fcl_objects):
            data = fcl.CollisionData(request=self._req)
            self.links.collide(self.obstacles, data, fcl.defaultCollisionCallback)
            if data.result.is_collision and not self._obstacles_exact(tfs):
                return False
        return self._self_clear(tfs, cen) and self._module_contact(tfs, cen) is None

    def _module_contact(self, tfs: dict, cen) -> Optional[tuple[int, int]]:
        """The first geometry pair of :attr:`module_pairs` in contact, or None."""
        for g, h in _near(self._module_culls, cen):
            self.exact[g].setTransform(tfs[g])
            self.exact[h].setTransform(tfs[h])
            if fcl.collide(self.exact[g], self.exact[h], self._req):
                return g, h
        return None

    def _geometry_name(self, g: int) -> str:
        n2 = 2 * len(self.dh)
        return self.attachments[g - n2].name if g >= n2 else f"link segment {g}"

    def _obstacles_exact(self, tfs: dict) -> bool:
        """Exact check of the (link, obstacle) pairs whose inflated boxes touch."""
        for s, tf in tfs.items():
            for ob in self.scene.fcl_objects:
                if not fcl.collide(self.fat[s], ob, self._req):
                    continue
                self.exact[s].setTransform(tf)
                if fcl.distance(self.exact[s], ob, self._dreq) < self.margin:
                    return False
        return True

    def _self_clear(self, tfs: dict, cen) -> bool:
        """Self pairs: bounding-sphere cull, margin-inflated collide, exact distance."""
        for s1, s2 in _near(self._pair_culls, cen):
            for s in (s1, s2):
                self.half_fat[s].setTransform(tfs[s])
            if not fcl.collide(self.half_fat[s1], self.half_fat[s2], self._req):
                continue
            for s in (s1, s2):
                self.exact[s].setTransform(tfs[s])
            if fcl.distance(self.exact[s1], self.exact[s2], self._dreq) < self.margin:
                return False
        return True

    def clearance(self, q: np.ndarray) -> Clearance:
        """Exact signed clearances of joint values q (n,) [rad] (for reasons and reports)."""
        seg = segments(self.dh, forward_kinematics(self.dh, np.asarray(q, dtype=float)[None], self.base))
        obst, selfc = exact_clearances(seg, self.width, self.scene)
        o_min, s_min, name, link = np.inf, np.inf, None, None
        if obst.size and np.isfinite(obst).any():
            s, o = np.unravel_index(np.argmin(obst[0]), obst[0].shape)
            o_min, link = float(obst[0, s, o]), int(s)
            name = self.obstacle_names[int(o)]
        if selfc.size:
            s_min = float(selfc.min())
        part = None
        if self.attachments:
            rot, cen = self.poses(np.asarray(q, dtype=float)[None])
        if self.attachments and self.scene.fcl_objects:
            for k, att in zip(self._att_ids, self.attachments):
                self.exact[k].setTransform(fcl.Transform(rot[0, k], cen[0, k]))
                for o, ob in enumerate(self.scene.fcl_objects):
                    d = float(fcl_signed(self.exact[k], ob)[0])
                    if d < o_min:
                        o_min, name, link, part = d, self.obstacle_names[o], None, att.name
        contact = None
        if len(self.module_pairs):  # module pairs need attachments, so rot/cen are set
            hit = self._module_contact({g: fcl.Transform(rot[0, g], cen[0, g]) for g in self.bodies}, cen[0])
            if hit is not None:
                contact = f"{self._geometry_name(hit[0])} touches {self._geometry_name(hit[1])}"
        return Clearance(o_min, name, link, s_min, part, contact)
