"""DH kinematics against the paper's Table 2 and against independent constructions."""
import numpy as np
from numpy.testing import assert_allclose

from modsynth.engine.synthesis.kinematics import (dh_transform, forward_kinematics, log_so3, matrix_from_rpy,
                               pose_matrix, rotation_geodesic, rpy_from_matrix)

TABLE2_DH = np.array([[0, 1.0367, 0.25], [0.3, 1.0624, 0], [0.3, 0, 0]])
TABLE2_THETA = np.array([[2.6063, 2.1362, 1.7242], [2.336, 2.8469, 2.0784], [1.4483, 0.2030, 0.6573]])
PAPER_TSLS = np.array([[0.3, 0, 0.5], [0.3, 0, 0.3], [0.1, 0.5, 0.5]])


def test_table2_reaches_the_paper_tsls():
    tool = forward_kinematics(TABLE2_DH, TABLE2_THETA)[:, -1, :3, 3]
    err = np.linalg.norm(tool - PAPER_TSLS, axis=1)
    assert err[0] < 1e-3 and err[2] < 1e-3
    assert err[1] < 0.032  # the paper's own residual at TSL 2 (3.07 cm)


def _rx(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])


def _rz(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


def _ry(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])


def _h(R=np.eye(3), p=np.zeros(3)):
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R, p
    return T


def test_dh_transform_is_rz_tz_tx_rx():
    rng = np.random.default_rng(0)
    for _ in range(20):
        a, al, d, th = rng.uniform(-2, 2, 4)
        ref = _h(_rz(th)) @ _h(p=[0, 0, d]) @ _h(p=[a, 0, 0]) @ _h(_rx(al))
        assert_allclose(dh_transform(a, al, d, th), ref, atol=1e-12)


def test_base_pose_composes_first():
    base = pose_matrix([0.1, -0.2, 0.3], [0.1, 0.2, 0.3])
    F = forward_kinematics(TABLE2_DH, TABLE2_THETA, base)
    F0 = forward_kinematics(TABLE2_DH, TABLE2_THETA)
    assert_allclose(F[:, -1], base @ F0[:, -1], atol=1e-12)


def test_rpy_is_fixed_xyz():
    rng = np.random.default_rng(1)
    for _ in range(20):
        r, p, y = rng.uniform(-1.5, 1.5, 3)
        R = _rz(y) @ _ry(p) @ _rx(r)
        assert_allclose(matrix_from_rpy([r, p, y]), R, atol=1e-12)
        assert_allclose(rpy_from_matrix(R), [r, p, y], atol=1e-9)


def test_geodesic_and_log():
    rng = np.random.default_rng(2)
    for ang in [1e-8, 0.3, 2.0, np.pi - 1e-6, np.pi]:
        u = rng.normal(size=3)
        u /= np.linalg.norm(u)
        K = np.array([[0, -u[2], u[1]], [u[2], 0, -u[0]], [-u[1], u[0], 0]])
        R = np.eye(3) + np.sin(ang) * K + (1 - np.cos(ang)) * K @ K  # Rodrigues
        assert abs(rotation_geodesic(np.eye(3), R) - ang) < 1e-6
        assert abs(np.linalg.norm(log_so3(R)) - ang) < 1e-6
