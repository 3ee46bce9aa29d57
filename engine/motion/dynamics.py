"""Rigid-body dynamics of a composed arm: pinocchio's RNEA over the mass model's bodies.

:class:`ArmDynamics` builds the pinocchio model of :func:`engine.motion.validity_pin.dh_model`
(the DH joints) and appends every body of :func:`engine.modules.mass_model.build_bodies` to the
joint that moves it, with the body's mass, COM and inertia about the COM; gravity is
(0, 0, -g) in the world (the base pose is the first joint's placement).  The joint
torques are the actuators' load, to compare with their nominal torques.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np

from modsynth.engine.modules.mass_model import Body, build_bodies
from modsynth.engine.motion.validity_pin import dh_model, mount


class ArmDynamics:
    """tau = M(q) qdd + C(q, qd) qd + g(q) of one composition.

    dh : (n, 3); base : (4, 4); bodies : base_link, link_1..link_n, tool, payload;
    gravity [m/s^2]; torque_limits : (n,) nominal torques [N m].
    """

    def __init__(self, dh: np.ndarray, base: np.ndarray, bodies: Sequence[Body], gravity: float,
                 torque_limits: np.ndarray):
        import pinocchio as pin

        self._pin = pin
        self.model, fixed = dh_model(dh, base)
        n = len(dh)
        for b, body in enumerate(bodies):
            if b == 0 or body.mass <= 0:  # the base does not move
                continue
            j, place = mount(b if b <= n else n + 1, n, base, fixed)
            inertia = pin.Inertia(body.mass, np.asarray(body.com, dtype=float), np.asarray(body.inertia, dtype=float))
            self.model.appendBodyToJoint(j, inertia, pin.SE3(place))
        self.model.gravity = pin.Motion(np.array([0.0, 0.0, -float(gravity), 0.0, 0.0, 0.0]))
        self.data = self.model.createData()
        self.torque_limits = np.asarray(torque_limits, dtype=float)
        if self.torque_limits.shape != (n,):
            raise ValueError(f"torque_limits must have shape ({n},), got {self.torque_limits.shape}")

    @classmethod
    def of_composition(cls, mapping, variants: str, catalog, base: np.ndarray, link_width: float,
                       payload_kg: float) -> "ArmDynamics":
        """The dynamics of the as-built ``mapping`` with units ``variants`` (e.g. "HLL")."""
        bodies = build_bodies(mapping, variants, catalog, link_width, payload_kg)
        limits = np.array([catalog.actuators[v].nominal_torque_nm for v in variants])
        return cls(mapping.dh, base, bodies, catalog.gravity_m_s2.value, limits)

    def __call__(self, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> np.ndarray:
        """Joint torques (n,) [N m] at q [rad], qd [rad/s], qdd [rad/s^2], each (n,)."""
        return np.array(self._pin.rnea(self.model, self.data, np.asarray(q, float), np.asarray(qd, float),
                                       np.asarray(qdd, float)))

    def torques(self, Q: np.ndarray, Qd: np.ndarray, Qdd: np.ndarray) -> np.ndarray:
        """Joint torques (M, n) [N m] along samples (M, n) of q, qd, qdd."""
        return np.array([self(q, v, a) for q, v, a in zip(Q, Qd, Qdd)]).reshape(len(Q), -1)

    def gravity(self, q: np.ndarray) -> np.ndarray:
        """g(q) (n,) [N m], the torques that hold the arm at rest at q (n,) [rad]."""
        return self._pin.computeGeneralizedGravity(self.model, self.data, np.asarray(q, dtype=float))

    def gravity_ratio(self, q: np.ndarray) -> np.ndarray:
        """|g(q)| / nominal torque (n,) at rest at q (n,) [rad]."""
        return np.abs(self.gravity(q)) / self.torque_limits


@dataclass
class _HeldClearance:
    """A validator's :class:`engine.motion.validity.Clearance` plus the gravity torque check."""

    inner: object
    ratio: np.ndarray  # (n,) |g(q)| / nominal

    def describe(self, margin: float) -> str:
        text = self.inner.describe(margin)
        j = int(np.argmax(self.ratio))
        if self.ratio[j] <= 1.0:
            return text
        held = f"joint {j + 1} needs {self.ratio[j]:.3f}x its nominal torque to hold the arm against gravity"
        return held if text == "clear" else f"{text}; {held}"


class HeldValidator:
    """A state validator whose valid states also hold the arm at rest within the nominal
    torques (|g(q)| <= nominal at every joint): the states where slowing down keeps the
    torques within limits, so a path through them can be timed under the torque limits.

    inner : a :class:`engine.motion.validity.StateValidator`; dynamics : :class:`ArmDynamics`;
    share : the largest |g(q)| / nominal of a valid state (below 1 keeps torque for
    accelerating, and room for a smoothed path between the planned states).
    """

    def __init__(self, inner, dynamics: ArmDynamics, share: float = 1.0):
        self.inner, self.dynamics, self.share = inner, dynamics, float(share)
        self.margin = inner.margin
        self._held = self.share * dynamics.torque_limits  # (n,) [N m] the |g(q)| that holds

    def with_share(self, share: float) -> "HeldValidator":
        """The same validator with another ``share``."""
        return HeldValidator(self.inner, self.dynamics, share)

    @property
    def checks(self) -> int:
        return self.inner.checks

    def holds(self, q) -> bool:
        """Whether ``share`` of the nominal torques holds the arm at rest at q (n,) [rad]."""
        return bool((np.abs(self.dynamics.gravity(q)) <= self._held).all())

    def is_valid(self, q) -> bool:
        """Collision-free by the margin and held against gravity at q (n,) [rad]."""
        return self.holds(q) and self.inner.is_valid(q)

    def check_many(self, Q: np.ndarray) -> np.ndarray:
        """Validity (N,) bool of Q (N, n) [rad]."""
        return np.array([self.is_valid(q) for q in np.atleast_2d(np.asarray(Q, dtype=float))], dtype=bool)

    def first_invalid(self, Q: np.ndarray) -> int:
        """Index of the first invalid row of Q (N, n), or -1."""
        return next((j for j, q in enumerate(np.atleast_2d(np.asarray(Q, dtype=float))) if not self.is_valid(q)), -1)

    def clearance(self, q: np.ndarray) -> _HeldClearance:
        """The inner validator's clearances at q, with the gravity check in ``describe``."""
        return _HeldClearance(self.inner.clearance(q), self.dynamics.gravity_ratio(q))
