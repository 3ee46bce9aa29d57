"""Process paths as rows of the task: what the synthesis sees of a path, and where.

:func:`expand` turns a spec with ``paths`` into the spec every stage reads: its
``task_locations`` are the visiting order, the user's TSLs with each path's *samples*
inserted after the TSL its ``after`` names (``returns_to`` indices follow their TSLs), and no
``paths``; the :class:`Layout` says which row is which and keeps the paths.  So the
synthesis reaches every sample as a TSL (with a continuity term between consecutive samples,
:mod:`engine.synthesis.objective`), the module mapping holds its torques there under the
path's wrench (:attr:`Layout.wrenches`), and the planning stage *follows* the path between
two consecutive samples of it (:mod:`engine.motion.follow`) instead of planning a free
move: every pose of the path, in order, is proven there.

The samples (:func:`subsample`): the path's first and last poses, then, greedily, the pose
farthest from the polyline of the samples so far (its position from the chord, its rotation
from the slerp, each over the pose's tolerance) or the middle of the longest stretch, until
every skipped pose is within its tolerance of that polyline and no stretch is longer than
:data:`MAX_GAP_M`, or :data:`MAX_PATH_SAMPLES` are taken.  :attr:`PathRows.skipped` gives the
bound on what the synthesis skipped: the largest deviation [m], [rad] of a skipped pose from
the samples' polyline and the longest stretch [m] between two samples.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

import numpy as np
from scipy.spatial.transform import Rotation, Slerp

from modsynth.engine.limits import MAX_PATH_SAMPLES
from modsynth.engine.spec import TaskLocation, TaskSpec
from modsynth.engine.tolerance import Tolerances, tolerances_for

MAX_GAP_M = 0.1  # [m] the longest stretch of a path between two samples (while samples are left)


@dataclass(frozen=True)
class PathRows:
    """One path's rows: ``path`` its index in the spec's ``paths``, ``rows`` the rows of its
    samples in the expanded spec (consecutive), ``poses`` the pose index of each sample,
    ``skipped`` the bound on what the samples skip (module doc)."""

    path: int
    rows: tuple[int, ...]
    poses: tuple[int, ...]
    skipped: dict


@dataclass(frozen=True)
class Layout:
    """Which row of the expanded spec is which.

    rows : per row, ("tsl", k) with k the index in the user's ``task_locations``, or
    ("path", p, i) for pose i of path p.  paths : the spec's paths (ProcessPath) and their
    :class:`PathRows`.  wrenches : (N, 6) [N, N m] the process wrench at each row (zero at TSLs).
    tolerances : per path, the tolerance model of every one of its poses (the spec's defaults applied).
    """

    rows: tuple[tuple, ...]
    paths: tuple
    path_rows: tuple[PathRows, ...]
    wrenches: np.ndarray
    tolerances: tuple[Tolerances, ...]

    def follow_of(self, k: int) -> Optional[PathRows]:
        """The rows of the path that rows k and k + 1 are consecutive samples of, else None."""
        return next((pr for pr in self.path_rows if k in pr.rows[:-1]), None)

    def followed_rows(self) -> set[int]:
        """The rows whose joint values the follow of their path sets (every sample but the first)."""
        return {r for pr in self.path_rows for r in pr.rows[1:]}

    def steps(self) -> np.ndarray:
        """(P, 2) int: the row pairs (k, k + 1) of consecutive samples of a path."""
        out = [(r, r + 1) for pr in self.path_rows for r in pr.rows[:-1]]
        return np.array(out, dtype=int).reshape(-1, 2)

    def describe(self) -> list[dict]:
        """result.json's ``task_sequence``: per row {"tsl": k} or {"path": p, "pose": i}."""
        return [{"tsl": r[1]} if r[0] == "tsl" else {"path": r[1], "pose": r[2]} for r in self.rows]


def pose_arrays(poses) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Positions (M, 3) [m], rotations (M, 3, 3) (identity without orientation) and
    oriented (M,) bool of a path's poses."""
    P = np.array([p.position for p in poses], dtype=float)
    oriented = np.array([p.orientation_rpy is not None for p in poses])
    rpy = np.array([p.orientation_rpy if p.orientation_rpy is not None else [0.0, 0.0, 0.0] for p in poses])
    return P, Rotation.from_euler("xyz", rpy).as_matrix(), oriented


def subsample(poses, tol_p: np.ndarray, tol_o: np.ndarray, most: int = MAX_PATH_SAMPLES,
              max_gap: float = MAX_GAP_M) -> tuple[list[int], dict]:
    """The sample indices (sorted, first and last included) of a path and the bound on what
    they skip (module doc).  tol_p (M,) [m], tol_o (M,) [rad]: each pose's tolerance scale."""
    P, R, oriented = pose_arrays(poses)
    M = len(P)
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(P, axis=0), axis=1))])
    rot = Rotation.from_matrix(R)
    chosen = [0, M - 1]

    def stretch(a: int, b: int) -> tuple[float, float, float, int]:
        """(worst normalized deviation, its position [m] and angle [rad] deviation, its index) in (a, b)."""
        if b - a < 2:
            return 0.0, 0.0, 0.0, -1
        i = np.arange(a + 1, b)
        u = (s[i] - s[a]) / (s[b] - s[a]) if s[b] > s[a] else (i - a) / (b - a)
        dp = np.linalg.norm(P[i] - (P[a] + u[:, None] * (P[b] - P[a])), axis=1)
        mid = Slerp([0.0, 1.0], rot[[a, b]])(u)
        do = np.where(oriented[i], (mid.inv() * rot[i]).magnitude(), 0.0)
        dev = np.maximum(dp / tol_p[i], do / tol_o[i])
        j = int(np.argmax(dev))
        return float(dev[j]), float(dp.max()), float(do.max()), int(i[j])

    while len(chosen) < most:
        best, split = 0.0, -1
        for a, b in zip(chosen, chosen[1:]):
            dev, _, _, j = stretch(a, b)
            gap = (s[b] - s[a]) / max_gap
            score, at = (dev, j) if dev >= gap else (gap, int(np.searchsorted(s, 0.5 * (s[a] + s[b]))))
            if score > 1.0 and b - a >= 2 and score > best:
                best, split = score, min(max(at, a + 1), b - 1)
        if split < 0:
            break
        chosen = sorted(chosen + [split])
    stats = [stretch(a, b) for a, b in zip(chosen, chosen[1:])]
    skipped = {"samples": len(chosen), "poses": M,
               "max_position_deviation_m": max(x[1] for x in stats),
               "max_orientation_deviation_rad": max(x[2] for x in stats),
               "max_stretch_m": float(max(s[b] - s[a] for a, b in zip(chosen, chosen[1:])))}
    return chosen, skipped


def expand(spec: TaskSpec) -> tuple[TaskSpec, Optional[Layout]]:
    """(the spec the stages read, its :class:`Layout`); ``spec`` itself and None without paths."""
    if not spec.paths:
        return spec, None
    N = len(spec.task_locations)
    placed: dict[int, list[int]] = {}  # after TSL k (-1: before the first) -> the paths there
    for i, p in enumerate(spec.paths):
        placed.setdefault(N - 1 if p.after is None else p.after, []).append(i)
    rows: list[tuple] = []
    locations: list[TaskLocation] = []
    row_of: dict[int, int] = {}
    path_rows: list[PathRows] = []
    wrenches: list[list[float]] = []
    tols = tuple(tolerances_for(p.poses, spec.position_tolerance, spec.orientation_tolerance) for p in spec.paths)

    def add_paths(k: int) -> None:
        for i in placed.get(k, []):
            path, tol = spec.paths[i], tols[i]
            idx, skipped = subsample(path.poses, tol.scale_p, np.maximum(tol.angle, 1e-6))
            first = len(locations)
            for j in idx:
                rows.append(("path", i, j))
                locations.append(TaskLocation.model_validate(path.poses[j].model_dump()))
                wrenches.append(path.wrench_vector())
            path_rows.append(PathRows(i, tuple(range(first, len(locations))), tuple(idx), skipped))

    add_paths(-1)
    for k, t in enumerate(spec.task_locations):
        row_of[k] = len(locations)
        rows.append(("tsl", k))
        r = t.returns_to
        locations.append(t if r is None else t.model_copy(update={"returns_to": row_of[r]}))
        wrenches.append([0.0] * 6)
        add_paths(k)
    out = spec.model_copy(update={"task_locations": locations, "paths": []})
    return out, Layout(tuple(rows), tuple(spec.paths), tuple(path_rows), np.array(wrenches, dtype=float), tols)
