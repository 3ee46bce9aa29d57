"""CoBRA goal-pose tolerance projections mapped to the TSL tolerance fields.

Timor's definitions (timor-python ``src/timor/task/Tolerance.py``, ``utilities/frames.py``;
written anew in :mod:`engine.projections`): each projection is checked on delta = T_d^-1 T
(the tool pose T relative to the nominal T_d), turned into the projection's
``toleranceFrame`` ("nominal", the default: delta itself; "world": R_d delta R_d^T), with
inclusive bounds, all of which must hold (Timor's Composed).

Where a shorthand of the spec expresses the bounds exactly, the importer writes it (so the
simple tasks import as before):

- ``x``/``y``/``z`` in one frame -> ``position_intervals`` with ``frame_rpy`` the nominal's
  rpy or [0, 0, 0]; ``r_sph`` [0, r] -> ``position_tolerance`` (a box inside the sphere, or
  a sphere inside the box, is the inner one alone);
- ``Theta_R`` [0, t] -> ``orientation_tolerance``; an ``N_*`` interval containing [-t, t]
  adds nothing; ``N_x`` = ``N_y`` = [0, 0] with ``N_z`` and ``Theta_R`` free, in a frame
  whose z is the nominal's z, allows exactly the rolls about the nominal's tool axis ->
  ``tool_axis`` within AXIS_WIDTH.

Any other set of bounds (two frames, ``r_cyl``, ``phi_cyl``, ``theta``, ``phi_sph``, an
``N_*`` box, a sphere cut by a box) becomes the TSL's ``tolerance``: the list of bounds as
they are.  Zero-width intervals are refused (no arm meets an exact value), except ``N_*``:
widened by AXIS_WIDTH either way, with a note.  A goal with no position bound is refused.
"""
from __future__ import annotations

from typing import Any, Optional

import numpy as np

from modsynth.engine.projections import FRAMES, PROJECTIONS, RANGE
from modsynth.engine.synthesis.kinematics import rpy_from_matrix

POSITION = ("r_sph", "x", "y", "z")  # the projections of the exact shorthands
ROTATION = ("Theta_R", "N_x", "N_y", "N_z")
# bounds within this of +-pi count as +-pi: the files write pi to 8 digits (3.14159265)
PI_SLACK = 1e-8
# the cone angle [rad] for CoBRA's exact tool axis (N_x = N_y = [0, 0]): the model needs
# angle > 0; Timor itself accepts within its rounding error 1e-12
AXIS_WIDTH = 1e-3


class CobraError(ValueError):
    """A task element that cannot be converted; the message names it."""


class _NotExact(CobraError):
    """The bounds are not one of the shorthands (sphere, box, geodesic, free roll)."""


def goal_tolerance(pose: dict, where: str, R_d: np.ndarray) -> tuple[dict, bool, Optional[str]]:
    """(TSL tolerance fields, whether the TSL keeps ``orientation_rpy``, a note for the
    description or None) of a CoBRA goal pose with nominal rotation R_d (3, 3)."""
    proj, tol = pose.get("toleranceProjection"), pose.get("tolerance")
    if proj is None and tol is None:
        return {}, True, None
    items = bound_items(pose, where)
    try:
        return _shorthand(items, where, R_d)
    except _NotExact:
        return _as_bounds(items, where)


def _as_bounds(items: list, where: str) -> tuple[dict, bool, Optional[str]]:
    """The TSL's ``tolerance``: every bound as it is, except that a zero-width N_* interval
    (which no arm meets but within rounding) is widened by AXIS_WIDTH either way (noted)."""
    bounds, widened = [], []
    for name, lo, hi, fr, at in items:
        if name.startswith("N_") and lo == hi:
            lo, hi = max(lo - AXIS_WIDTH, -np.pi), min(hi + AXIS_WIDTH, np.pi)
            widened.append(name)
        bounds.append({"projection": name, "interval": [lo, hi], "frame": fr})
    note = (f"{where}: the zero-width {', '.join(widened)} intervals were widened by {AXIS_WIDTH} rad either way."
            if widened else None)
    return {"tolerance": bounds}, True, note


def _shorthand(items: list, where: str, R_d: np.ndarray) -> tuple[dict, bool, Optional[str]]:
    """The TSL fields of the bounds where a shorthand expresses them exactly, else _NotExact."""
    if any(name not in POSITION + ROTATION for name, *_ in items) or \
            any(name in ("r_sph", "Theta_R") and lo != 0.0 for name, lo, *_ in items):
        raise _NotExact(where)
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
    raise _NotExact(where)


def bound_items(pose: dict, where: str) -> list[tuple[str, float, float, str, str]]:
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
        if name not in PROJECTIONS:
            raise CobraError(f"{at}: {name!r} is not a projection Timor defines; supported: {', '.join(PROJECTIONS)}")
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
        a, b = RANGE[name]
        if lo < a - PI_SLACK or hi > b + PI_SLACK:
            raise CobraError(f"{where}.tolerance[{i}]: the interval of {name!r} must lie in [{a:g}, {b:g}], "
                             f"got {iv!r}")
        lo, hi = max(lo, a), min(hi, b)
        if lo == hi and not name.startswith("N_"):
            raise CobraError(f"{where}.tolerance[{i}]: the interval of {name!r} has zero width; the TSL model "
                             "needs lo < hi (no arm meets an exact value): give the width you accept")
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
            raise _NotExact(at)  # intervals in two frames: not one box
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
            raise _NotExact(boxes[0][4])  # a sphere cut by a box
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
