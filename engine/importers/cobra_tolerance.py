"""CoBRA goal-pose tolerance projections mapped to the TSL tolerance fields, exactly or refused.

Timor's definitions (timor-python ``src/timor/task/Tolerance.py``, ``utilities/frames.py``):
each projection is checked on delta = T_d^-1 T (the tool pose T relative to the nominal
T_d), turned into the projection's ``toleranceFrame`` ("nominal", the default: delta
itself; "world": R_d delta R_d^T), with inclusive bounds:

- ``x``/``y``/``z`` (CartesianXYZ): the translation of delta, i.e. R_d^T (p - p_d) in the
  nominal frame or p - p_d in the world frame -> ``position_intervals`` with ``frame_rpy``
  the nominal's rpy or [0, 0, 0];
- ``r_sph`` [0, r]: |p - p_d| <= r -> ``position_tolerance`` (frame-free);
- ``Theta_R`` [0, t]: the rotation angle of delta -> ``orientation_tolerance`` (frame-free);
- ``N_x``/``N_y``/``N_z`` (RotationAxis, bounds within [-pi, pi]): the components of the
  rotation VECTOR (axis times angle, scipy's rotvec) of delta in the frame.  A box in
  rotation-vector space is neither a geodesic ball nor a tool-axis cone, so it is read only
  where it is exact: an interval containing [-t, t] is implied by ``Theta_R`` [0, t] (or by
  nothing: t = pi) and adds nothing; ``N_x`` = ``N_y`` = [0, 0] with ``N_z`` and
  ``Theta_R`` free, in a frame whose z is the nominal's z, allows exactly the rolls about
  the nominal's tool axis -> ``tool_axis`` (see AXIS_WIDTH).  Any other N interval is refused.

Several intervals combine as Timor's Composed (AND): x/y/z in one frame intersect per
axis; x/y/z in two different frames, or a sphere and a box where neither contains the
other, are not one TSL region and are refused.  Zero-width intervals are refused (the
TSL model needs lo < hi: no arm meets an exact offset), except N_x = N_y = [0, 0] above.
"""
from __future__ import annotations

from typing import Any, Optional

import numpy as np

from modsynth.engine.synthesis.kinematics import rpy_from_matrix

POSITION = ("r_sph", "x", "y", "z")
ROTATION = ("Theta_R", "N_x", "N_y", "N_z")
FRAMES = ("nominal", "world")
# bounds within this of +-pi count as +-pi: the files write pi to 8 digits (3.14159265)
PI_SLACK = 1e-8
# the cone angle [rad] for CoBRA's exact tool axis (N_x = N_y = [0, 0]): the model needs
# angle > 0; Timor itself accepts within its rounding error 1e-12
AXIS_WIDTH = 1e-3


class CobraError(ValueError):
    """A task element that cannot be converted; the message names it."""


def goal_tolerance(pose: dict, where: str, R_d: np.ndarray) -> tuple[dict, bool, Optional[str]]:
    """(TSL tolerance fields, whether the TSL keeps ``orientation_rpy``, a note for the
    description or None) of a CoBRA goal pose with nominal rotation R_d (3, 3)."""
    proj, tol = pose.get("toleranceProjection"), pose.get("tolerance")
    if proj is None and tol is None:
        return {}, True, None
    items = _items(pose, where)
    frame_of = {"nominal": np.asarray(R_d, float), "world": np.eye(3)}
    fields = _position([x for x in items if x[0] in POSITION], where, frame_of)
    thetas = [hi for name, _, hi, _, _ in items if name == "Theta_R"]
    t = min(thetas) if thetas else np.pi
    rest = [x for x in items if x[0].startswith("N_") and not (x[1] <= -t + PI_SLACK and x[2] >= t - PI_SLACK)]
    if not rest:
        if thetas:
            fields["orientation_tolerance"] = t
        return fields, bool(thetas), None
    if _exact_axis(rest, t, R_d, frame_of):
        note = (f"{where}: N_x = N_y = [0, 0] (the tool axis exactly the nominal's z, the roll free) "
                f"became tool_axis within {AXIS_WIDTH} rad.")
        return {**fields, "tool_axis": {"angle": AXIS_WIDTH}}, True, note
    name, lo, hi, _, at = rest[0]
    raise CobraError(f"{at}: {name!r} [{lo}, {hi}] bounds a component of the rotation vector of the "
                     "relative rotation (Timor's RotationAxis); the TSL tolerances (a geodesic angle, a "
                     "tool-axis cone) cannot express it exactly, and it is not implied by Theta_R. Read: N "
                     "intervals containing [-Theta_R, Theta_R], and N_x = N_y = [0, 0] with N_z and "
                     "Theta_R free (a free roll)")


def _items(pose: dict, where: str) -> list[tuple[str, float, float, str, str]]:
    """(name, lo, hi, frame name, label) of each projection, checked as Timor does."""
    proj, tol = pose.get("toleranceProjection"), pose.get("tolerance")
    if not isinstance(proj, list) or not isinstance(tol, list):
        raise CobraError(f"{where}.toleranceProjection: toleranceProjection and tolerance must be lists")
    if len(proj) != len(tol):
        raise CobraError(f"{where}.tolerance: {len(tol)} intervals for {len(proj)} projections")
    frames = pose.get("toleranceFrame", ["nominal"] * len(proj))
    if not isinstance(frames, list) or len(frames) != len(proj):
        raise CobraError(f"{where}.toleranceFrame: must list one frame per projection ({len(proj)})")
    out = []
    for i, (name, iv, fr) in enumerate(zip(proj, tol, frames)):
        at = f"{where}.toleranceProjection[{i}]"
        if name not in POSITION + ROTATION:
            raise CobraError(f"{at}: {name!r} is not supported (it is not a box, sphere, geodesic or free-roll "
                             f"region); supported: {', '.join(POSITION + ROTATION)}")
        if fr not in FRAMES:
            raise CobraError(f"{where}.toleranceFrame[{i}]: {fr!r} is not supported (modsynth reads no frame "
                             f"tree; supported: {', '.join(FRAMES)})")
        try:
            lo, hi = (float(x) for x in iv)
        except (TypeError, ValueError):
            raise CobraError(f"{where}.tolerance[{i}]: the interval of {name!r} must be [lo, hi], got {iv!r}") from None
        if not (np.isfinite(lo) and np.isfinite(hi)) or lo > hi:
            raise CobraError(f"{where}.tolerance[{i}]: the interval of {name!r} must be finite with lo <= hi, "
                             f"got {iv!r}")
        if name in ("r_sph", "Theta_R") and (lo != 0.0 or not hi > 0 or (name == "Theta_R" and hi > np.pi)):
            raise CobraError(f"{where}.tolerance[{i}]: the interval of {name!r} must be [0, hi] with hi > 0 "
                             f"(a sphere or a geodesic ball about the nominal; Theta_R hi <= pi), got {iv!r}")
        if name.startswith("N_") and (lo < -np.pi - PI_SLACK or hi > np.pi + PI_SLACK):
            raise CobraError(f"{where}.tolerance[{i}]: the interval of {name!r} must lie in [-pi, pi], got {iv!r}")
        if name in ("x", "y", "z") and lo == hi:
            raise CobraError(f"{where}.tolerance[{i}]: the interval of {name!r} has zero width; the TSL model "
                             "needs lo < hi (no arm meets an exact offset): give the width you accept")
        out.append((name, lo, hi, fr, at))
    return out


def _position(items: list, where: str, frame_of: dict) -> dict:
    """The position fields of the r_sph and x/y/z items (refused where not one region)."""
    spheres = [hi for name, _, hi, _, _ in items if name == "r_sph"]
    boxes = [x for x in items if x[0] in ("x", "y", "z")]
    if not spheres and not boxes:
        raise CobraError(f"{where}.toleranceProjection: the position must be bounded (r_sph or x/y/z)")
    r = min(spheres) if spheres else None
    if not boxes:
        return {"position_tolerance": r}
    F = frame_of[boxes[0][3]]
    lo, hi = np.full(3, -np.inf), np.full(3, np.inf)
    for name, a, b, fr, at in boxes:
        if not np.allclose(frame_of[fr], F, atol=1e-12, rtol=0):
            raise CobraError(f"{at}: {name!r} in the {fr!r} frame, but {boxes[0][0]!r} is in the {boxes[0][3]!r} "
                             "frame: intervals in two frames do not make one box (one tolerance frame per TSL)")
        k = "xyz".index(name)
        lo[k], hi[k] = max(lo[k], a), min(hi[k], b)
        if not lo[k] < hi[k]:
            raise CobraError(f"{at}: the {name!r} intervals intersect in [{lo[k]}, {hi[k]}], empty or zero width")
    bounded = np.isfinite(lo)
    if r is not None:
        if np.linalg.norm(np.maximum(np.abs(lo), np.abs(hi))) <= r:
            pass  # the box lies in the sphere: the box alone is exact
        elif np.all((lo[bounded] <= -r) & (hi[bounded] >= r)):
            return {"position_tolerance": r}  # the sphere lies in the box
        else:
            raise CobraError(f"{boxes[0][4]}: x/y/z intervals together with r_sph: a sphere cut by a box (neither "
                             "inside the other) is not one TSL region; give either")
    iv: dict[str, Any] = {"xyz"[k]: [float(lo[k]), float(hi[k])] for k in range(3) if bounded[k]}
    iv["frame_rpy"] = rpy_from_matrix(F).tolist()
    return {"position_intervals": iv}


def _exact_axis(rest: list, t: float, R_d: np.ndarray, frame_of: dict) -> bool:
    """Whether the N items left are N_x = N_y = [0, 0] in one frame whose z is the nominal's
    z, with Theta_R free: exactly the rolls about the nominal tool axis."""
    names = {x[0] for x in rest}
    zero = all(abs(lo) <= 1e-12 and abs(hi) <= 1e-12 for _, lo, hi, _, _ in rest)
    F = [frame_of[x[3]] for x in rest]
    same = all(np.allclose(f, F[0], atol=1e-12, rtol=0) for f in F)
    return (names == {"N_x", "N_y"} and zero and same and t >= np.pi - PI_SLACK
            and abs(float(F[0][:, 2] @ np.asarray(R_d)[:, 2])) >= 1.0 - 1e-12)
