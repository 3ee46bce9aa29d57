"""H/L variant sequences, static gravity torques and the ranking (paper sec. 4).

Sequences follow the paper's assembly rules: Heavy before Light (H -> H, H -> L,
L -> L, never L -> H) and at most ``epsilon + 1`` modules of a kind in series
(epsilon = 3 for both actuators of Table 1, so at most 4).  For n = 2..8 this gives
C_n = 5 - |n - 4| = {3, 4, 5, 4, 3, 2, 1} sequences.

For each sequence the static gravity torque tau (N, n) [N m] that joint i must supply
to hold the arm at every TSL configuration is

    tau_i = -z_{i-1} . sum_{bodies b moved by joint i} (c_b - o_{i-1}) x (m_b g),

g = (0, 0, -gravity) in the world frame, with the bodies of
:func:`engine.modules.mass_model.build_bodies` (module masses at the joints, link masses
along the segments, payload at the tool).  This is pinocchio's
``computeGeneralizedGravity`` for the same URDF.  A sequence is feasible when every
|tau_i| <= the nominal torque of joint i's actuator.  Feasible sequences rank by least
total mass, then least peak torque ratio (max |tau| / nominal); infeasible ones follow
by peak ratio.  The first feasible sequence is selected.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

import numpy as np

from modsynth.engine.modules.catalog import Catalog
from modsynth.engine.modules.mass_model import Body, body_poses, build_bodies, total_mass
from modsynth.engine.modules.mapping import Mapping


def sequences(n: int, max_heavy: int = 4, max_light: int = 4) -> list[str]:
    """Every H^h L^(n-h) with h <= max_heavy and n - h <= max_light, most Heavy first."""
    if n < 1:
        raise ValueError(f"n must be >= 1, got {n}")
    lo, hi = max(0, n - max_light), min(n, max_heavy)
    return ["H" * h + "L" * (n - h) for h in range(hi, lo - 1, -1)]


def gravity_torques(bodies: list[Body], dh: np.ndarray, theta: np.ndarray, base: np.ndarray,
                    gravity: float) -> np.ndarray:
    """Static holding torques (N, n) [N m] at joint values theta (N, n) [rad]."""
    dh = np.asarray(dh, dtype=float)
    poses = body_poses(dh, theta, base)  # (N, B, 4, 4)
    n = dh.shape[0]
    com_local = np.array([np.append(b.com, 1.0) for b in bodies])  # (B, 4)
    c = np.einsum("nbij,bj->nbi", poses, com_local)[..., :3]  # (N, B, 3)
    m = np.array([b.mass for b in bodies])
    moved_by = np.array([b.joint for b in bodies])  # body moves with joints 1..joint
    g = np.array([0.0, 0.0, -gravity])
    tau = np.zeros((poses.shape[0], n))
    for i in range(1, n + 1):
        axis_frame = poses[:, i]  # link_i frame: origin o_{i-1}, z = z_{i-1}
        z, o = axis_frame[:, :3, 2], axis_frame[:, :3, 3]
        sel = moved_by >= i
        r = c[:, sel] - o[:, None]
        moment = np.cross(r, m[sel, None] * g).sum(axis=1)  # (N, 3)
        tau[:, i - 1] = -np.einsum("ni,ni->n", z, moment)
    return tau


@dataclass(frozen=True)
class Combination:
    """One variant sequence evaluated at the TSL configurations."""

    variants: str
    feasible: bool
    peak_torque_ratio: float
    mass_kg: float
    torques: np.ndarray  # (N, n) [N m]
    ratios: np.ndarray  # (N, n) |tau| / nominal

    def to_dict(self) -> dict:
        return {"variants": self.variants, "feasible": self.feasible,
                "peak_torque_ratio": float(self.peak_torque_ratio), "mass_kg": float(self.mass_kg),
                "torques_nm": self.torques.tolist()}


def wrench_torques(dh: np.ndarray, theta: np.ndarray, base: np.ndarray, wrenches: np.ndarray) -> np.ndarray:
    """J(q)^T w (N, n) [N m]: the joint torques that a wrench w (N, 6) [N, N m] on the tool
    (world frame, acting on the arm) takes off the holding torques, at theta (N, n) [rad]."""
    from modsynth.engine.motion.chain import Chain
    from modsynth.engine.motion.follow import wrench_torques as along

    return along(Chain.from_dh(np.asarray(dh, dtype=float), None, base), theta, wrenches)


def evaluate(mapping: Mapping, variants: str, cat: Catalog, theta: np.ndarray, base: np.ndarray,
             link_width: float, payload_kg: float, wrenches: Optional[np.ndarray] = None) -> Combination:
    """Static torques, ratios and mass of one sequence: gravity, minus J^T w where a process
    wrench acts (wrenches (N, 6) [N, N m] per row of theta, world frame; None: none)."""
    bodies = build_bodies(mapping, variants, cat, link_width, payload_kg)
    tau = gravity_torques(bodies, mapping.dh, theta, base, cat.gravity_m_s2.value)
    if wrenches is not None and np.any(wrenches):
        tau = tau - wrench_torques(mapping.dh, theta, base, wrenches)
    nominal = np.array([cat.actuators[v].nominal_torque_nm for v in variants])
    ratios = np.abs(tau) / nominal
    peak = float(ratios.max())
    return Combination(variants, bool(peak <= 1.0), peak, total_mass(bodies), tau, ratios)


def path_energy(mapping: Mapping, variants: str, cat: Catalog, base: np.ndarray, link_width: float,
                payload_kg: float, paths: list[np.ndarray]) -> float:
    """Work [J] the actuators do against gravity along planned paths, quasi-static.

    paths : list of (M, n) joint-space polylines [rad].  E = sum over every step and
    joint of |tau_j(q_mid) dq_j| with the static gravity torques of this sequence at the
    step's midpoint: no regeneration, no inertial or friction terms.
    """
    bodies = build_bodies(mapping, variants, cat, link_width, payload_kg)
    total = 0.0
    for q in paths:
        q = np.atleast_2d(np.asarray(q, dtype=float))
        if len(q) < 2:
            continue
        tau = gravity_torques(bodies, mapping.dh, 0.5 * (q[1:] + q[:-1]), base, cat.gravity_m_s2.value)
        total += float(np.sum(np.abs(tau * np.diff(q, axis=0))))
    return total


def _order(c: Combination) -> tuple:
    """Sort key: feasible first by (mass, peak ratio), then infeasible by (peak ratio, mass)."""
    if c.feasible:
        return (0, c.mass_kg, c.peak_torque_ratio)
    return (1, c.peak_torque_ratio, c.mass_kg)


def rank(mapping: Mapping, cat: Catalog, theta: np.ndarray, base: np.ndarray,
         link_width: float, payload_kg: float, wrenches: Optional[np.ndarray] = None) -> list[Combination]:
    """Every allowed sequence evaluated at theta (N, n) [rad] (under wrenches (N, 6), see
    :func:`evaluate`), in ranking order."""
    seqs = sequences(mapping.n, cat.modules_in_series("H"), cat.modules_in_series("L"))
    combos = [evaluate(mapping, s, cat, theta, base, link_width, payload_kg, wrenches) for s in seqs]
    return sorted(combos, key=_order)
