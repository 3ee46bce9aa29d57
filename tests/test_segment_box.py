"""The exact segment-box signed distance of the optimizer's clearance constraints
(:func:`engine.synthesis.collision.segment_box_min`) against brute force: the signed
distance sampled densely along each segment (the least sample bounds the minimum from
above, and the function is 1-Lipschitz in the point, so it lies within |u| dt / 2 below),
and against python-fcl's distance for segments clear of the box."""
from __future__ import annotations

import fcl
import numpy as np

from modsynth.engine.spec import TaskSpec
from modsynth.engine.synthesis.collision import build_scene, segment_box_distances, segment_box_min


def _sdf(p: np.ndarray, half: np.ndarray) -> np.ndarray:  # the textbook box signed distance
    q = np.abs(p) - half
    return np.linalg.norm(np.maximum(q, 0.0), axis=-1) + np.minimum(q.max(axis=-1), 0.0)


def test_the_minimum_along_a_segment_matches_dense_sampling() -> None:
    rng = np.random.default_rng(7)
    Q = 1000
    a = rng.normal(size=(Q, 3)) * 0.3
    u = rng.normal(size=(Q, 3)) * 0.4
    u[:300, 0] = 0.0  # parallel to a face
    u[300:400, :2] = 0.0  # along an axis
    u[400:500] = 0.0  # a point
    a[500:800] *= 0.05  # starting inside the box
    half = rng.uniform(0.02, 0.3, size=(Q, 3))
    d, t = segment_box_min(a, u, half)
    ts = np.linspace(0.0, 1.0, 4001)
    sampled = _sdf(a[:, None] + ts[None, :, None] * u[:, None], half[:, None]).min(axis=1)
    step = np.linalg.norm(u, axis=1) * (ts[1] - ts[0]) / 2
    assert np.all(d <= sampled + 1e-12)
    assert np.all(d >= sampled - step - 1e-12)
    assert np.all((t >= 0) & (t <= 1))
    np.testing.assert_allclose(_sdf(a + t[:, None] * u, half), d, atol=1e-12)  # t is where it is attained
    assert (d < 0).sum() > 150 and (d > 0).sum() > 450  # both sides were tested


def test_segment_box_distances_agree_with_fcl_outside() -> None:
    spec = TaskSpec.model_validate({"task_locations": [{"position": [0.5, 0, 0]}], "obstacles": [
        {"type": "box", "size": [0.2, 0.1, 0.3], "position": [0.3, -0.1, 0.2], "rpy": [0.3, -0.2, 0.9]}]})
    scene = build_scene(spec)
    rng = np.random.default_rng(3)
    p0 = rng.uniform(-0.2, 0.8, size=(300, 3))
    p1 = p0 + rng.normal(size=(300, 3)) * 0.2
    dist, t, normal = segment_box_distances(p0, p1, scene, cutoff=10.0)
    box = scene.fcl_objects[0]
    checked = 0
    for k in range(300):
        if dist[k, 0] <= 1e-4:
            continue
        seg = fcl.CollisionObject(fcl.Capsule(1e-9, float(np.linalg.norm(p1[k] - p0[k]))), _segment_tf(p0[k], p1[k]))
        res = fcl.DistanceResult()
        ref = fcl.distance(seg, box, fcl.DistanceRequest(), res)
        assert abs(dist[k, 0] - ref) < 1e-6, (k, dist[k, 0], ref)
        checked += 1
    assert checked > 100
    np.testing.assert_allclose(np.linalg.norm(normal[:, 0], axis=1), 1.0, atol=1e-9)


def _segment_tf(p0: np.ndarray, p1: np.ndarray) -> fcl.Transform:
    """The pose of a z-axis capsule from p0 to p1."""
    z = (p1 - p0) / max(np.linalg.norm(p1 - p0), 1e-12)
    x = np.cross(z, [1.0, 0, 0] if abs(z[0]) < 0.9 else [0, 1.0, 0])
    x /= np.linalg.norm(x)
    R = np.column_stack([x, np.cross(z, x), z])
    return fcl.Transform(R, (p0 + p1) / 2)
