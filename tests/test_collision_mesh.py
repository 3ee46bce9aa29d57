"""Capsule-to-mesh clearances (the optimizer's mesh path) against brute force: a cube given
as a triangle mesh, distances from dense samples along each segment to the exact box."""
import numpy as np

from modsynth.engine.spec import TaskSpec
from modsynth.engine.synthesis.collision import build_scene, segment_mesh_distances

CUBE_V = [[x, y, z] for x in (-0.1, 0.1) for y in (-0.1, 0.1) for z in (-0.1, 0.1)]
CUBE_F = [[0, 1, 3], [0, 3, 2], [4, 6, 7], [4, 7, 5], [0, 4, 5], [0, 5, 1],
          [2, 3, 7], [2, 7, 6], [0, 2, 6], [0, 6, 4], [1, 5, 7], [1, 7, 3]]
CENTER = np.array([0.4, 0.1, 0.3])
RPY = [0.3, -0.2, 0.5]


def _box_distance(points: np.ndarray) -> np.ndarray:
    """Exact distance [m] of world points (P, 3) outside the cube."""
    from scipy.spatial.transform import Rotation
    R = Rotation.from_euler("xyz", RPY).as_matrix()
    local = (points - CENTER) @ R
    return np.linalg.norm(np.maximum(np.abs(local) - 0.1, 0.0), axis=1)


def test_capsule_mesh_distance_matches_brute_force():
    spec = TaskSpec.model_validate({"task_locations": [{"position": [0.3, 0, 0.3]}], "obstacles": [
        {"type": "mesh", "vertices": CUBE_V, "faces": CUBE_F, "position": CENTER.tolist(), "rpy": RPY}]})
    scene = build_scene(spec)
    rng = np.random.default_rng(5)
    p0 = CENTER + rng.normal(size=(40, 3)) * 0.3
    p1 = p0 + rng.normal(size=(40, 3)) * 0.15
    s = np.linspace(0.0, 1.0, 4001)
    ref_d = np.array([_box_distance(a + s[:, None] * (b - a)).min() for a, b in zip(p0, p1)])
    outside = ref_d > 0.03  # crossings report FCL's penetration depth instead (a lower bound)
    assert outside.sum() >= 20
    radius = 0.02
    dist, t, normal = segment_mesh_distances(p0, p1, radius, scene)
    np.testing.assert_allclose(dist[outside, 0], ref_d[outside] - radius, atol=2e-4)
    np.testing.assert_allclose(np.linalg.norm(normal[outside, 0], axis=1), 1.0, atol=1e-9)
    # the reported parameter is a nearest point (the minimizer may be a flat run: compare distances)
    at_t = [_box_distance((a + tk * (b - a))[None])[0] for a, b, tk in zip(p0, p1, t[:, 0])]
    np.testing.assert_allclose(np.array(at_t)[outside], ref_d[outside], atol=2e-4)
    # a degenerate segment is a sphere
    d0, _, _ = segment_mesh_distances(p0[:1], p0[:1], radius, scene)
    np.testing.assert_allclose(d0[0, 0], _box_distance(p0[:1])[0] - radius, atol=1e-6)
