"""Tasks made from a known arm: sample an arm within the bounds, take its tool poses
at N configurations as the TSLs, and add boxes that clear its links.

The clearance of the added boxes is checked with this module's own geometry
(sampled points of the link boxes against the obstacle boxes), not the engine's.
"""
from __future__ import annotations

import numpy as np

from modsynth.engine.spec import TaskSpec


def _dh_T(a, alpha, d, th):
    ct, st, ca, sa = np.cos(th), np.sin(th), np.cos(alpha), np.sin(alpha)
    return np.array([[ct, -st * ca, st * sa, a * ct], [st, ct * ca, -ct * sa, a * st],
                     [0, sa, ca, d], [0, 0, 0, 1.0]])


def chain(dh, q):
    """Frames (n + 1, 4, 4) of the DH arm at joint values q (n,), base at the origin."""
    F = [np.eye(4)]
    for (a, al, d), th in zip(dh, q):
        F.append(F[-1] @ _dh_T(a, al, d, th))
    return np.array(F)


def polyline(dh, q):
    """Vertices (2n + 1, 3) of the link polyline o_0, o_0 + d_1 z_0, o_1, ..."""
    F = chain(dh, q)
    pts = [F[0][:3, 3]]
    for i, (a, al, d) in enumerate(dh):
        pts.append(F[i][:3, 3] + d * F[i][:3, 2])
        pts.append(F[i + 1][:3, 3])
    return np.array(pts)


def rpy(R):
    return [float(np.arctan2(R[2, 1], R[2, 2])), float(np.arctan2(-R[2, 0], np.hypot(R[0, 0], R[1, 0]))),
            float(np.arctan2(R[1, 0], R[0, 0]))]


def _seg_point_dist(P, a, b):
    ab = b - a
    t = np.clip(((P - a) @ ab) / max(ab @ ab, 1e-18), 0, 1)
    return np.linalg.norm(P - (a + t[:, None] * ab), axis=1)


def known_arm_task(n: int, N: int, seed: int, n_boxes: int = 4, box: float = 0.08,
                   width: float = 0.04, delta: float = 0.005, clear: float = 0.06):
    """(spec, dh (n, 3), q (N, n)) of a task that the sampled n-DoF arm does.

    Boxes of side ``box`` are placed so that every one of their surface sample points is
    at least ``clear`` + width from every link segment at every configuration.
    """
    rng = np.random.default_rng(seed)
    need = np.sqrt(2.0) * width + delta + 0.015  # capsule self clearance with room to spare
    qs, segs_all, tries = [], [], 0
    while len(qs) < N:
        if tries % 200 == 0:  # (re)sample the arm
            dh = np.column_stack([rng.uniform(0.12, 0.35, n), rng.uniform(-1.4, 1.4, n),
                                  rng.uniform(0.12, 0.35, n)])
            qs, segs_all = [], []
        tries += 1
        q = rng.uniform(-np.pi, np.pi, n)
        pts = polyline(dh, q)
        segs = list(zip(pts[:-1], pts[1:]))
        # self clearance of non-consecutive segments, sampled
        ok = all(np.min([_seg_point_dist(np.linspace(*segs[i], 20), *segs[j]).min()]) > need
                 for i in range(len(segs)) for j in range(i + 2, len(segs)))
        if ok:
            qs.append(q)
            segs_all += segs
    q = np.array(qs)
    tls = []
    for qq in q:
        T = chain(dh, qq)[-1]
        tls.append({"position": T[:3, 3].tolist(), "orientation_rpy": rpy(T[:3, :3])})
    reach = float(np.sum(dh[:, 0] + dh[:, 2]))
    boxes = []
    g = np.linspace(-box / 2, box / 2, 5)
    cube = np.array([[x, y, z] for x in g for y in g for z in g])
    for _ in range(500):
        if len(boxes) == n_boxes:
            break
        c = rng.uniform(-reach, reach, 3)
        P = cube + c
        if all(_seg_point_dist(P, a, b).min() > clear + width for a, b in segs_all):
            boxes.append({"type": "box", "size": [box] * 3, "position": c.tolist(), "rpy": [0, 0, 0]})
    spec = TaskSpec.model_validate({
        "task_locations": tls, "obstacles": boxes, "link_width": width, "safety_margin": delta,
        "bounds": {"a": [0.0, 0.5], "alpha": [-np.pi / 2, np.pi / 2], "d": [0.0, 0.5],
                   "theta": [-np.pi, np.pi]},
        "seed": seed,
    })
    return spec, dh, q
