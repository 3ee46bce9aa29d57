"""The one tolerance model of the TSLs: every stage asks it whether a tool pose meets a TSL.

Position kinds (per TSL):

* ``SPHERE`` (default): ``|p - p_d| <= position_tolerance``.
* ``BOX`` (``position_intervals``): u = F^T (p - p_d), the offset in the tolerance frame F
  (world <- frame rotation), has ``lo_i <= u_i <= hi_i`` on every bounded axis i (a free
  axis has lo = -inf, hi = inf).

Orientation kinds:

* ``NONE``: a position-only TSL.
* ``GEODESIC`` (default with ``orientation_rpy``): angle(R, R_d) <= orientation_tolerance.
* ``AXIS`` (``tool_axis``): angle(R e_z, d) <= angle; the roll about the tool axis is free.

Normalized errors are 1 on the tolerance's edge (<= 1 is satisfied).  The least-squares
residual used by the synthesis and the own IK solvers is, per TSL,
``e_p = S (p - p_d) - c`` (3) and ``e_o = W * vec(R - R_d)`` (9, row-major): S = I / r for
a sphere; for a box S = diag(1 / h) F^T and c = centre / h (h the half-widths, 0 rows for
free axes), so the residual pulls to the box's centre and |e_p,i| <= 1 is inside; W is
1 / (sqrt(2) tol) on all nine entries for a geodesic (norm 2 sin(phi / 2) / tol) and
1 / (2 sin(angle / 2)) on the third column only for an axis (|z - d| = 2 sin(phi / 2),
exactly 1 on the cone's edge).  The own IK solvers (engine/motion/ik.py) use the same position
residual with a dead zone (:meth:`Tolerances.position_residual`) and rotation vectors.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Optional, Sequence

import numpy as np

from modsynth.engine.projections import FRAMES, PROJECTIONS, deviation, project
from modsynth.engine.spec import TaskLocation, TaskSpec
from modsynth.engine.synthesis.kinematics import log_so3, matrix_from_rpy

SPHERE, BOX = 0, 1
NONE, GEODESIC, AXIS = 0, 1, 2
ROT0 = PROJECTIONS.index("N_x")  # codes >= ROT0 bound the rotation
METRIC = [PROJECTIONS.index(p) for p in ("x", "y", "z", "r_cyl", "r_sph")]
GENERAL_INSIDE = 0.5  # the other bounds' residuals vanish in the inner half of each interval
FREE_SCALE_P = 0.01  # [m] the position scale of a TSL whose position no metric bound limits


@dataclass(frozen=True)
class Tolerances:
    """Tolerances of N TSLs (arrays with a leading N; :meth:`at` gives one TSL, N = 1).

    position (N, 3) [m]; rotation (N, 3, 3) goal rotations (identity when position-only);
    p_kind (N,) SPHERE | BOX; radius (N,) [m] (SPHERE); frame (N, 3, 3) tolerance frames;
    lo, hi (N, 3) [m] intervals (BOX, +-inf where free); o_kind (N,) NONE | GEODESIC |
    AXIS; angle (N,) [rad]; axis (N, 3) unit tool-axis directions (AXIS).
    g_code, g_frame (N, B) int: the other bounds (:mod:`engine.projections`: an index into
    PROJECTIONS, -1 for none; 0 nominal, 1 world), g_lo, g_hi (N, B) their intervals.
    """

    position: np.ndarray
    rotation: np.ndarray
    p_kind: np.ndarray
    radius: np.ndarray
    frame: np.ndarray
    lo: np.ndarray
    hi: np.ndarray
    o_kind: np.ndarray
    angle: np.ndarray
    axis: np.ndarray
    g_code: np.ndarray
    g_frame: np.ndarray
    g_lo: np.ndarray
    g_hi: np.ndarray

    def at(self, k: int) -> "Tolerances":
        """The tolerances of TSL k alone (N = 1)."""
        return Tolerances(**{f: getattr(self, f)[k:k + 1] for f in self.__dataclass_fields__})

    def tile(self, B: int) -> "Tolerances":
        """One TSL's tolerances (N = 1) repeated B times, to check B poses at once."""
        return Tolerances(**{f: np.repeat(getattr(self, f), B, axis=0) for f in self.__dataclass_fields__})

    @property
    def default(self) -> np.ndarray:
        """(N,) bool: sphere and geodesic (or none), the kinds TRAC-IK's targets express."""
        return (self.p_kind == SPHERE) & (self.o_kind != AXIS) & ~self.general

    @property
    def general(self) -> np.ndarray:
        """(N,) bool: the TSL has bounds beyond the sphere, box, geodesic and tool axis."""
        return (self.g_code >= 0).any(axis=1)

    @property
    def fixed_components(self) -> np.ndarray:
        """(N,) int: the pose components a TSL fixes, by count (each bounded position axis,
        3 for a geodesic orientation, 2 for a tool axis; the other bounds not counted)."""
        pos = np.where(self.p_kind == BOX, np.sum(np.isfinite(self.lo) | np.isfinite(self.hi), axis=1), 3)
        return pos + np.where(self.o_kind == GEODESIC, 3, np.where(self.o_kind == AXIS, 2, 0))

    @property
    def oriented(self) -> np.ndarray:
        """(N,) bool: the orientation is bounded (a geodesic, a tool axis or a rotation projection)."""
        return (self.o_kind != NONE) | (self.g_code >= ROT0).any(axis=1)

    # -- the other bounds (engine.projections) ----------------------------------
    def _general(self, T: np.ndarray, grad: bool = False):
        return project(self.g_code, self.g_frame, self.position, self.rotation, T, grad)

    def general_normalized(self, T: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(N,) normalized errors of the position and of the rotation bounds among the other
        bounds: |f - centre| / half-width, 1 on the edge (0 where there are none)."""
        f = self._general(T)
        half = 0.5 * (self.g_hi - self.g_lo)
        with np.errstate(invalid="ignore", divide="ignore"):
            e = np.where(self.g_code >= 0, np.abs(f - 0.5 * (self.g_lo + self.g_hi)) / half, 0.0)
        rot = self.g_code >= ROT0
        return np.where(rot, 0.0, e).max(axis=1, initial=0.0), np.where(rot, e, 0.0).max(axis=1, initial=0.0)

    def general_residual(self, T: np.ndarray, inside: float = GENERAL_INSIDE):
        """The other bounds' least-squares residuals at tool poses T (N, 4, 4): (e (N, B),
        de/dp (N, B, 3) [1/m], de/dw (N, B, 3) [1/rad], w a world rotation perturbation).
        e = sign(u) max(|u| - inside, 0) / (1 - inside), u = (f - centre) / half-width (angles
        wrapped): 0 in the inner part of the interval, 1 on its edge, C1 when squared."""
        f, dfdp, dfdw = self._general(T, grad=True)
        half = np.where(self.g_code >= 0, 0.5 * (self.g_hi - self.g_lo), 1.0)
        u = deviation(self.g_code, f, 0.5 * (self.g_lo + self.g_hi)) / half
        out = (np.abs(u) > inside) & (self.g_code >= 0)
        e = np.where(out, np.sign(u) * (np.abs(u) - inside), 0.0) / (1.0 - inside)
        scale = np.where(out, 1.0 / (half * (1.0 - inside)), 0.0)[..., None]
        return e, dfdp * scale, dfdw * scale

    # -- checks ---------------------------------------------------------------
    def offsets(self, p: np.ndarray) -> np.ndarray:
        """Tool positions p (N, 3) [m] -> offsets from the TSLs in their tolerance frames (N, 3)."""
        return np.einsum("nji,nj->ni", self.frame, p - self.position)

    def errors(self, T: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Tool poses T (N, 4, 4) -> (distance from the TSL [m], orientation angle [rad]: the
        geodesic, or the tool axis's angle from its direction; 0 when not asked) (N,) each."""
        ep = np.linalg.norm(T[:, :3, 3] - self.position, axis=1)
        geo = np.linalg.norm(log_so3(T[:, :3, :3] @ np.swapaxes(self.rotation, 1, 2)), axis=1)
        tilt = np.arccos(np.clip(np.einsum("ni,ni->n", T[:, :3, 2], self.axis), -1.0, 1.0))
        eo = np.where(self.o_kind == GEODESIC, geo, np.where(self.o_kind == AXIS, tilt, 0.0))
        return ep, eo

    def normalized(self, T: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Tool poses T (N, 4, 4) -> normalized (position, orientation) errors (N,) each:
        1 on the tolerance's edge, <= 1 satisfied."""
        ep, eo = self.errors(T)
        centre, half = self._centre_half()
        with np.errstate(invalid="ignore"):
            box = np.where(np.isfinite(half), np.abs(self.offsets(T[:, :3, 3]) - centre) / half, 0.0).max(axis=1)
        e_p = np.where(self.p_kind == BOX, box, ep / np.where(self.p_kind == SPHERE, self.radius, 1.0))
        e_o = np.where(self.o_kind == NONE, 0.0, eo / self.angle)
        if self.g_code.shape[1]:
            g_p, g_o = self.general_normalized(T)
            e_p, e_o = np.maximum(e_p, g_p), np.maximum(e_o, g_o)
        return e_p, e_o

    def satisfied(self, T: np.ndarray, inside: float = 1.0) -> np.ndarray:
        """(N,) bool: every TSL met by T (N, 4, 4), within ``inside`` times its tolerance."""
        e_p, e_o = self.normalized(T)
        return (e_p <= inside) & (e_o <= inside)

    def margin(self, T: np.ndarray) -> np.ndarray:
        """(N,) 1 - the larger normalized error: > 0 inside, 0 on the edge, < 0 outside."""
        e_p, e_o = self.normalized(T)
        return 1.0 - np.maximum(e_p, e_o)

    def misses(self, T: np.ndarray) -> list[Optional[str]]:
        """Per TSL: how the tool pose T (N, 4, 4) misses it, or None when it is met."""
        ep, eo = self.errors(T)
        e_p, e_o = self.normalized(T)
        u = self.offsets(T[:, :3, 3])
        g = self._general(T)
        out: list[Optional[str]] = []
        for k in range(len(ep)):
            why = []
            if e_p[k] > 1.0 and self.p_kind[k] == SPHERE:
                why.append(f"position error {ep[k]:.4f} m > {self.radius[k]:.4f} m")
            elif e_p[k] > 1.0 and self.p_kind[k] == BOX and np.isfinite(self.lo[k]).any():
                bad = [f"{'xyz'[i]} offset {u[k, i]:.4f} m outside [{self.lo[k, i]:.4f}, {self.hi[k, i]:.4f}] m"
                       for i in range(3) if not self.lo[k, i] <= u[k, i] <= self.hi[k, i]]
                why += ["; ".join(bad) + " (tolerance frame)"] if bad else []
            if e_o[k] > 1.0 and self.o_kind[k] != NONE and eo[k] > self.angle[k]:
                what = "orientation error" if self.o_kind[k] == GEODESIC else "tool axis tilt"
                why.append(f"{what} {eo[k]:.4f} rad > {self.angle[k]:.4f} rad")
            why += [f"{PROJECTIONS[c]} ({FRAMES[fr]} frame) {v:.4f} outside [{a:.4f}, {b:.4f}]"
                    for c, fr, v, a, b in zip(self.g_code[k], self.g_frame[k], g[k], self.g_lo[k], self.g_hi[k])
                    if c >= 0 and not a <= v <= b]
            out.append("; ".join(why) or None)
        return out

    # -- least-squares residual (see the module docstring) --------------------
    def _centre_half(self) -> tuple[np.ndarray, np.ndarray]:
        with np.errstate(invalid="ignore"):
            return np.nan_to_num(0.5 * (self.lo + self.hi)), 0.5 * (self.hi - self.lo)

    @property
    def pos_weight(self) -> np.ndarray:
        """S (N, 3, 3) [1/m]."""
        _, half = self._centre_half()
        w = np.where(np.isfinite(half), 1.0 / half, 0.0)
        box = w[:, :, None] * np.swapaxes(self.frame, 1, 2)
        sphere = np.eye(3)[None] / np.where(self.p_kind == SPHERE, self.radius, 1.0)[:, None, None]
        return np.where((self.p_kind == BOX)[:, None, None], box, sphere)

    @property
    def pos_offset(self) -> np.ndarray:
        """c (N, 3), dimensionless."""
        centre, half = self._centre_half()
        c = np.where(np.isfinite(half), centre / half, 0.0)
        return np.where((self.p_kind == BOX)[:, None], c, 0.0)

    def position_residual(self, p: np.ndarray, deadzone: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
        """(e (N, 3), de/dp (N, 3, 3) [1/m]) at tool positions p (N, 3): ``S (p - p_d) - c``,
        with each box axis's |e_i| <= ``deadzone`` counted as met (the IK aims anywhere in
        the box's inner part, whose centre the arm may not reach)."""
        S = self.pos_weight
        e = np.einsum("nij,nj->ni", S, p - self.position) - self.pos_offset
        box = (self.p_kind == BOX)[:, None]
        act = ~box | (np.abs(e) > deadzone)
        e = np.where(box, np.sign(e) * np.maximum(np.abs(e) - deadzone, 0.0), e)
        return e, S * act[:, :, None]

    @property
    def ori_target(self) -> np.ndarray:
        """R_d (N, 3, 3): the goal rotation, its third column the tool axis for AXIS."""
        R = self.rotation.copy()
        R[:, :, 2] = np.where((self.o_kind == AXIS)[:, None], self.axis, R[:, :, 2])
        return R

    @property
    def ori_weight(self) -> np.ndarray:
        """W (N, 9), row-major entries of R - R_d."""
        geo = np.ones((len(self.angle), 9)) / (np.sqrt(2.0) * self.angle[:, None])
        ax = np.zeros((len(self.angle), 9))
        ax[:, 2::3] = 1.0 / (2.0 * np.sin(0.5 * np.minimum(self.angle, np.pi)))[:, None]
        kind = self.o_kind[:, None]
        return np.where(kind == GEODESIC, geo, np.where(kind == AXIS, ax, 0.0))

    # -- scales -----------------------------------------------------------------
    @property
    def reach_radius(self) -> np.ndarray:
        """(N,) [m] the farthest the position region reaches from the TSL (inf: a free axis)."""
        far = np.maximum(np.abs(self.lo), np.abs(self.hi))
        r = np.where(self.p_kind == BOX, np.linalg.norm(far, axis=1), self.radius)
        sph = np.where(self.g_code == PROJECTIONS.index("r_sph"), self.g_hi, np.inf).min(axis=1, initial=np.inf)
        return np.minimum(r, sph)

    @property
    def scale_p(self) -> np.ndarray:
        """(N,) [m] a finite position scale: the radius, or the smallest bounded half-width (of
        the box and the metric bounds), else FREE_SCALE_P."""
        _, half = self._centre_half()
        s = np.where(self.p_kind == BOX, np.where(np.isfinite(half), half, np.inf).min(axis=1), self.radius)
        metric = np.isin(self.g_code, METRIC)
        g = np.where(metric, 0.5 * (self.g_hi - self.g_lo), np.inf).min(axis=1, initial=np.inf)
        s = np.minimum(s, g)
        return np.where(np.isfinite(s), s, FREE_SCALE_P)


def tolerances_of(spec: TaskSpec) -> Tolerances:
    """The tolerance model of ``spec.task_locations`` in spec order (spec defaults applied)."""
    return tolerances_for(spec.task_locations, spec.position_tolerance, spec.orientation_tolerance)


def tolerances_for(locations: Sequence[TaskLocation], position_tolerance: float,
                   orientation_tolerance: float) -> Tolerances:
    """The tolerance model of TSLs, with these defaults (sphere [m], geodesic [rad])."""
    rows, general = [], []
    for t in locations:
        R = matrix_from_rpy(np.asarray(t.orientation_rpy)) if t.orientation_rpy is not None else np.eye(3)
        p = np.asarray(t.position, dtype=float)
        if t.tolerance is not None:
            row, extra = _bounds_row(t, R)
            rows.append((p, R, *row))
            general.append(extra)
            continue
        general.append([])
        iv = t.position_intervals
        lo, hi = np.full(3, -np.inf), np.full(3, np.inf)
        frame = R
        if iv is not None:
            for i, b in enumerate((iv.x, iv.y, iv.z)):
                if b is not None:
                    lo[i], hi[i] = b
            if iv.frame_rpy is not None:
                frame = matrix_from_rpy(np.asarray(iv.frame_rpy))
        ax = t.tool_axis
        if ax is not None:
            d = np.asarray(ax.direction, dtype=float) if ax.direction is not None else R[:, 2]
            o_kind, angle, axis = AXIS, ax.angle, d / np.linalg.norm(d)
        elif t.orientation_rpy is not None:
            o_kind, angle, axis = GEODESIC, t.orientation_tolerance or orientation_tolerance, R[:, 2]
        else:
            o_kind, angle, axis = NONE, orientation_tolerance, R[:, 2]
        rows.append((p, R, BOX if iv is not None else SPHERE,
                     np.nan if iv is not None else t.position_tolerance or position_tolerance,
                     frame, lo, hi, o_kind, angle, axis))
    cols = [np.array(c, dtype=float) if i not in (2, 7) else np.array(c, dtype=int)
            for i, c in enumerate(zip(*rows))]
    B = max(len(g) for g in general)
    g = np.full((len(rows), B, 4), -1.0)
    for k, extra in enumerate(general):
        if extra:
            g[k, :len(extra)] = extra
    return Tolerances(*cols, g[..., 0].astype(int), np.maximum(g[..., 1], 0).astype(int), g[..., 2], g[..., 3])


def _bounds_row(t: TaskLocation, R: np.ndarray) -> tuple[tuple, list[tuple]]:
    """(the model's row after position and rotation, the other bounds (code, frame, lo, hi))
    of a TSL's CoBRA bounds: r_sph [0, r] is the sphere, the x/y/z of the first frame that
    has any the box, Theta_R [0, t] the geodesic; every other bound is kept as it is."""
    bounds = [(b.projection, b.frame, *b.interval) for b in t.tolerance]
    extra: list[tuple] = []
    radius = min((hi for name, _, lo, hi in bounds if name == "r_sph" and lo == 0.0), default=None)
    angle = min((hi for name, _, lo, hi in bounds if name == "Theta_R" and lo == 0.0), default=None)
    box_frame = next((fr for name, fr, _, _ in bounds if name in ("x", "y", "z")), None)
    lo3, hi3 = np.full(3, -np.inf), np.full(3, np.inf)
    for name, fr, lo, hi in bounds:
        if name in ("x", "y", "z") and fr == box_frame:
            k = "xyz".index(name)
            lo3[k], hi3[k] = max(lo3[k], lo), min(hi3[k], hi)
        elif (name == "r_sph" and lo == 0.0 and box_frame is None and hi == radius) or \
                (name == "Theta_R" and lo == 0.0 and hi == angle):
            continue  # the sphere, the geodesic
        else:
            extra.append((PROJECTIONS.index(name), FRAMES.index(fr), lo, hi))
    frame = np.eye(3) if box_frame == "world" else R
    if box_frame is None and radius is not None:
        pos = (SPHERE, radius, frame, lo3, hi3)
    else:  # the box (all axes free when no x/y/z is given)
        pos = (BOX, np.nan, frame, lo3, hi3)
    ori = (GEODESIC, angle, R[:, 2]) if angle is not None else (NONE, np.pi, R[:, 2])
    return (*pos, *ori), extra
