"""The fixed link model of a DH arm (issue "Design engine", item 4).

Joint i (1-based) contributes two segments, in chain order:
  * the d-segment, from o_{i-1} along z_{i-1}, length |d_i|;
  * the a-segment, from o_{i-1} + d_i z_{i-1} along x_i, length |a_i|, ending at o_i.
Together they form one polyline from the base origin to the tool.

Each non-degenerate segment (length >= ``MIN_SEGMENT``) is a box of square section
``link_width`` and of the segment's length (no end overhang).  The box frame has its
local z along the segment; its cross-section axes are (x_i, z_{i-1} x x_i) for the
d-segment (the segment turns with joint i) and (y_i, z_i) for the a-segment.

Self clearance is checked for every pair of non-degenerate segments that are not
consecutive in the list of non-degenerate segments (chain order).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from modsynth.engine.synthesis.kinematics import cross

MIN_SEGMENT = 1e-4  # [m]: shorter segments are degenerate (no box)


@dataclass(frozen=True)
class Segments:
    """Segments of an arm at N configurations.

    start, end : (N, 2n, 3) [m] world endpoints.
    rot : (N, 2n, 3, 3) box orientation (local z along the segment).
    length : (2n,) [m].
    own_motion : (2n,) index of the elementary motion (see
        :func:`engine.synthesis.kinematics.elementary_screws`) that sets the segment's length;
        motions with a smaller index move the segment rigidly.
    """

    start: np.ndarray
    end: np.ndarray
    rot: np.ndarray
    length: np.ndarray
    own_motion: np.ndarray

    @property
    def solid(self) -> np.ndarray:
        """(2n,) bool: non-degenerate segments."""
        return self.length >= MIN_SEGMENT

    def center(self) -> np.ndarray:
        """(N, 2n, 3) box centers [m]."""
        return 0.5 * (self.start + self.end)


def segments(dh: np.ndarray, frames: np.ndarray) -> Segments:
    """Segments of the arm with DH table ``dh`` (n, 3) at ``frames`` (N, n + 1, 4, 4)."""
    dh = np.asarray(dh, dtype=float)
    n = dh.shape[0]
    N = frames.shape[0]
    o_prev = frames[:, :-1, :3, 3]
    z_prev = frames[:, :-1, :3, 2]
    R_i = frames[:, 1:, :3, :3]
    x_i = R_i[..., 0]
    mid = o_prev + dh[None, :, 2, None] * z_prev
    start = np.stack([o_prev, mid], axis=2).reshape(N, 2 * n, 3)
    end = np.stack([mid, frames[:, 1:, :3, 3]], axis=2).reshape(N, 2 * n, 3)
    rot_d = np.stack([x_i, cross(z_prev, x_i), z_prev], axis=-1)
    rot_a = np.stack([R_i[..., 1], R_i[..., 2], x_i], axis=-1)
    rot = np.stack([rot_d, rot_a], axis=2).reshape(N, 2 * n, 3, 3)
    length = np.abs(np.stack([dh[:, 2], dh[:, 0]], axis=1).reshape(2 * n))
    own = (4 * np.arange(n)[:, None] + np.array([1, 2])[None, :]).reshape(2 * n)
    return Segments(start, end, rot, length, own)


def self_pairs(length: np.ndarray) -> np.ndarray:
    """Segment pairs checked for self clearance, shape (P, 2) of indices into the 2n segments."""
    solid = np.flatnonzero(np.asarray(length) >= MIN_SEGMENT)
    pairs = [(solid[i], solid[j]) for i in range(len(solid)) for j in range(i + 2, len(solid))]
    return np.array(pairs, dtype=int).reshape(-1, 2)


def candidate_pairs(n: int) -> np.ndarray:
    """All pairs (s, s') with s' >= s + 2 among the 2n segments: shape (P, 2).

    The optimizer keeps this fixed-size superset and masks the pairs that
    :func:`self_pairs` does not check for the current lengths.
    """
    m = 2 * n
    pairs = [(i, j) for i in range(m) for j in range(i + 2, m)]
    return np.array(pairs, dtype=int).reshape(-1, 2)


def active_pair_mask(length: np.ndarray, pairs: np.ndarray) -> np.ndarray:
    """(P,) bool: which of ``pairs`` are checked for the given segment lengths."""
    act = {tuple(p) for p in self_pairs(length).tolist()}
    return np.array([tuple(p) in act for p in pairs.tolist()], dtype=bool)
