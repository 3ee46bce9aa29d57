"""Orientation-exact joint values along a 1-parameter family (n = 4) or the finite set (n = 3)."""
from __future__ import annotations

import numpy as np


def Rz(t):
    c, s = np.cos(t), np.sin(t)
    R = np.zeros(np.shape(t) + (3, 3))
    R[..., 0, 0], R[..., 0, 1], R[..., 1, 0], R[..., 1, 1], R[..., 2, 2] = c, -s, s, c, 1.0
    return R


def Rx(a):
    c, s = np.cos(a), np.sin(a)
    R = np.zeros(np.shape(a) + (3, 3))
    R[..., 0, 0], R[..., 1, 1], R[..., 1, 2], R[..., 2, 1], R[..., 2, 2] = 1.0, c, -s, s, c
    return R


def free_joint(alpha: np.ndarray) -> np.ndarray:
    """(T,) best free joint index (0-based) for n = 4 twist tuples alpha (T, 4), -1 if degenerate."""
    s = np.abs(np.sin(alpha))
    score = np.stack([np.minimum(s[:, 1], s[:, 2]),
                      np.where(np.maximum(s[:, 0], s[:, 1]) > 1e-6, s[:, 2], 0),
                      np.where(np.maximum(s[:, 1], s[:, 2]) > 1e-6, s[:, 0], 0),
                      np.minimum(s[:, 0], s[:, 1])], 1)
    f = np.argmax(score, 1)
    return np.where(score.max(1) > 0.1, f, -1)


def _three(Mpp, N1, N2):
    """Solve Rz(ti) N1 Rz(tj) N2 Rz(tk) = Mpp for both branches.  Arrays (..., 3, 3).
    Returns ti, tj, tk (2, ...) and slack (...) (> 0: reachable; < 0 how far the cosine is out)."""
    a = np.swapaxes(N1, -1, -2)[..., :, 2]  # N1^T e_z
    b = N2[..., :, 2]  # N2 e_z
    P = a[..., 0] * b[..., 0] + a[..., 1] * b[..., 1]
    Q = a[..., 1] * b[..., 0] - a[..., 0] * b[..., 1]
    Rr = Mpp[..., 2, 2] - a[..., 2] * b[..., 2]
    h = np.hypot(P, Q) + 1e-15
    c = Rr / h
    slack = 1.0 - np.abs(c)
    phi = np.arctan2(Q, P)
    acc = np.arccos(np.clip(c, -1, 1))
    tj = np.stack([phi + acc, phi - acc])
    c, s = np.cos(tj), np.sin(tj)
    rb = np.stack([c * b[..., 0] - s * b[..., 1], s * b[..., 0] + c * b[..., 1], np.broadcast_to(b[..., 2], c.shape)], -1)
    u = np.einsum("...ij,...j->...i", N1[None], rb)  # N1 Rz(tj) N2 e_z
    m = Mpp[..., :, 2]
    ti = np.arctan2(m[..., 1], m[..., 0])[None] - np.arctan2(u[..., 1], u[..., 0])
    ra = np.stack([c * a[..., 0] + s * a[..., 1], -s * a[..., 0] + c * a[..., 1], np.broadcast_to(a[..., 2], c.shape)], -1)
    w = np.einsum("...ji,...j->...i", N2[None], ra)  # N2^T Rz(-tj) N1^T e_z
    mr = Mpp[..., 2, :]
    tk = np.arctan2(w[..., 1], w[..., 0]) - np.arctan2(mr[..., 1], mr[..., 0])
    return ti, tj, tk, slack


def curve_thetas(alpha: np.ndarray, f: np.ndarray, Mrel: np.ndarray, tf: np.ndarray):
    """Joint values meeting the orientations exactly.

    alpha (T, n); f (T,) free joint (n = 4; ignored for n = 3); Mrel (N, 3, 3) = R_base^T R_target;
    tf (K,) samples of the free joint.  Returns theta (T, N, 2K, n) and slack (T, N, 2K)
    (branch-major: index = branch * K + k)."""
    T, n = alpha.shape
    N = Mrel.shape[0]
    X = Rx(alpha)  # (T, n, 3, 3)
    if n == 3:
        K = 1
        Mpp = np.einsum("nij,tjk->tnik", Mrel, np.swapaxes(X[:, 2], -1, -2))[:, :, None]  # (T,N,1,3,3)
        N1 = np.broadcast_to(X[:, None, None, 0], Mpp.shape)
        N2 = np.broadcast_to(X[:, None, None, 1], Mpp.shape)
        ti, tj, tk, sl = _three(Mpp, N1, N2)
        th = np.stack([ti, tj, tk], -1)  # (2, T, N, 1, 3)
        th = np.moveaxis(th, 0, 3).reshape(T, N, 2, 3)
        return th, np.repeat(sl, 2, axis=2).reshape(T, N, 2)
    K = len(tf)
    Zf = Rz(tf)  # (K, 3, 3)
    th = np.zeros((2, T, N, K, 4))
    slack = np.zeros((T, N, K))
    for fi in range(4):
        sel = np.where(f == fi)[0]
        if sel.size == 0:
            continue
        Xs = X[sel][:, None, None]  # (t, 1, 1, 4, 3, 3)
        Xt = np.swapaxes(Xs, -1, -2)
        Mr = Mrel[None, :, None]  # (1, N, 1, 3, 3)
        Zk = Zf[None, None]  # (1, 1, K, 3, 3)
        Xs0, Xs1, Xs2, Xs3 = (Xs[..., i, :, :] for i in range(4))
        Xt0, Xt1, Xt2, Xt3 = (Xt[..., i, :, :] for i in range(4))
        if fi == 0:  # Rz1 X0 Rz2 X1 Rz3 X2 Rz4 X3: free t1 -> (Rz(-t1) M X3^T) via X0^T
            Mpp = Xt0 @ np.swapaxes(Zk, -1, -2) @ Mr @ Xt3
            N1, N2, idx = Xs1, Xs2, (1, 2, 3)
        elif fi == 1:
            Mpp = Mr @ Xt3
            N1, N2, idx = Xs0 @ Zk @ Xs1, Xs2, (0, 2, 3)
        elif fi == 2:
            Mpp = Mr @ Xt3
            N1, N2, idx = Xs0, Xs1 @ Zk @ Xs2, (0, 1, 3)
        else:
            Mpp = Mr @ Xt3 @ np.swapaxes(Zk, -1, -2) @ Xt2
            N1, N2, idx = Xs0, Xs1, (0, 1, 2)
        shape = np.broadcast_shapes(Mpp.shape, N1.shape, N2.shape)
        Mpp, N1, N2 = (np.broadcast_to(v, shape) for v in (Mpp, N1, N2))
        ti, tj, tk, sl = _three(Mpp, N1, N2)
        tmp = np.zeros((2, len(sel), N, K, 4))
        for col, v in zip(idx, (ti, tj, tk)):
            tmp[..., col] = v
        tmp[..., fi] = tf
        th[:, sel] = tmp
        slack[sel] = sl
    th = np.moveaxis(th, 0, 2).reshape(T, N, 2 * K, 4)
    return th, np.concatenate([slack, slack], axis=2)
