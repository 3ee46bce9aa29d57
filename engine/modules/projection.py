"""Batched variable-projection kinematics for fixed twist tuples (numpy only).

Item b of a batch: twists alpha[b] (n,), a-column mask afree[b] (n,) (a_i held 0 where
False), joint values theta[b] (N, n).  Lengths L = [a_1..a_n, d_1..d_n] enter the tool
position linearly once the angles are fixed:  p_j = t_base + A_j(theta, alpha) L.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Frame:
    """The task data the residual needs (engine conventions, objective.Evaluator)."""

    Rb: np.ndarray  # (3, 3) base rotation
    tb: np.ndarray  # (3,) base position
    S: np.ndarray  # (N, 3, 3) position weight
    bvec: np.ndarray  # (N, 3) S (p_d - t_b) + c
    Rd: np.ndarray  # (N, 3, 3)
    W: np.ndarray  # (N, 9)
    lo: np.ndarray  # (2n,) length bounds (a..., d...)
    hi: np.ndarray  # (2n,)


def frame_of(task, n: int) -> Frame:
    t = task.targets.tol
    S, c = t.pos_weight, t.pos_offset
    tb = task.base[:3, 3]
    b = np.einsum("nij,nj->ni", S, task.targets.position - tb) + c
    bd = task.bounds
    lo = np.r_[np.full(n, bd[0, 0]), np.full(n, bd[2, 0])]
    hi = np.r_[np.full(n, bd[0, 1]), np.full(n, bd[2, 1])]
    return Frame(task.base[:3, :3].copy(), tb.copy(), S, b, t.ori_target, t.ori_weight, lo, hi)


def _cross(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    return np.stack([u[..., 1] * v[..., 2] - u[..., 2] * v[..., 1],
                     u[..., 2] * v[..., 0] - u[..., 0] * v[..., 2],
                     u[..., 0] * v[..., 1] - u[..., 1] * v[..., 0]], axis=-1)


def rotations(alpha: np.ndarray, theta: np.ndarray, Rb: np.ndarray) -> np.ndarray:
    """Cumulative rotations R_0..R_n (B, N, n+1, 3, 3); alpha (B, n), theta (B, N, n).

    R_{k+1} = R_k Rz(theta) Rx(alpha), column by column (no small matmuls)."""
    B, N, n = theta.shape
    ct, st = np.cos(theta)[..., None], np.sin(theta)[..., None]
    ca, sa = np.cos(alpha)[:, None, :, None], np.sin(alpha)[:, None, :, None]
    R = np.empty((B, N, n + 1, 3, 3))
    R[:, :, 0] = Rb
    c0, c1, c2 = (np.broadcast_to(Rb[:, j], (B, N, 3)) for j in range(3))
    for k in range(n):
        c, s_ = ct[:, :, k], st[:, :, k]
        u = c * c0 + s_ * c1
        v = -s_ * c0 + c * c1
        c0, c1, c2 = u, ca[:, :, k] * v + sa[:, :, k] * c2, -sa[:, :, k] * v + ca[:, :, k] * c2
        R[:, :, k + 1, :, 0], R[:, :, k + 1, :, 1], R[:, :, k + 1, :, 2] = c0, c1, c2
    return R


def axes_matrix(alpha: np.ndarray, theta: np.ndarray, Rb: np.ndarray, afree: np.ndarray) -> np.ndarray:
    """design_matrix(rotations(...)) without storing the rotations: (B, N, 3, 2n)."""
    B, N, n = theta.shape
    ct, st = np.cos(theta)[..., None], np.sin(theta)[..., None]
    ca, sa = np.cos(alpha)[:, None, :, None], np.sin(alpha)[:, None, :, None]
    A = np.empty((B, N, 3, 2 * n))
    c0, c1, c2 = (np.broadcast_to(Rb[:, j], (B, N, 3)) for j in range(3))
    for k in range(n):
        A[:, :, :, n + k] = c2
        c, s_ = ct[:, :, k], st[:, :, k]
        u = c * c0 + s_ * c1
        v = -s_ * c0 + c * c1
        c0, c1, c2 = u, ca[:, :, k] * v + sa[:, :, k] * c2, -sa[:, :, k] * v + ca[:, :, k] * c2
        A[:, :, :, k] = c0 * afree[:, None, k, None]
    return A


def weigh(S: np.ndarray, A: np.ndarray) -> np.ndarray:
    """S_j A_j for A (T, N, P, 3, m): a scale for the default sphere tolerances."""
    iso = np.allclose(S, S[:, :1, :1] * np.eye(3))
    if iso:
        return A * S[:, 0, 0][None, :, None, None, None]
    return np.einsum("nij,tnpjk->tnpik", S, A)


def design_matrix(R: np.ndarray, afree: np.ndarray) -> np.ndarray:
    """A (B, N, 3, 2n): columns X_1..X_n (a) and Z_0..Z_{n-1} (d), a columns masked."""
    X = R[:, :, 1:, :, 0]  # (B, N, n, 3)
    Z = R[:, :, :-1, :, 2]
    X = X * afree[:, None, :, None]
    return np.concatenate([X, Z], axis=2).swapaxes(2, 3)


def solve_lengths(M: np.ndarray, b: np.ndarray, cmask: np.ndarray, lo: np.ndarray, hi: np.ndarray,
                  passes: int = 3, reg: np.ndarray | None = None) -> np.ndarray:
    """Bounded linear least squares min ||M L - b|| per item by a few active-set passes.

    M (B, K, m), b (B, K), cmask (B, m) usable columns (others held 0).  Returns L (B, m)."""
    B, K, m = M.shape
    MtM = np.swapaxes(M, 1, 2) @ M
    if reg is not None:
        MtM = MtM + reg[:, :, None] * np.eye(m)
    Mtb = (np.swapaxes(M, 1, 2) @ b[..., None])[..., 0]
    fixed = ~cmask
    val = np.zeros((B, m))
    eye = np.eye(m)
    ridge = (1e-9 * np.einsum("bii->b", MtM) / m + 1e-9)[:, None, None]
    for _ in range(passes):
        free = ~fixed
        H = MtM * (free[:, :, None] & free[:, None, :]) + eye * (fixed[:, :, None] + ridge)
        g = np.where(free, Mtb - (MtM @ (val * fixed)[..., None])[..., 0], val)
        L = np.linalg.solve(H, g[..., None])[..., 0]
        L = np.where(fixed, val, L)
        out = free & ((L < lo - 1e-9) | (L > hi + 1e-9))
        if not out.any():
            break
        val = np.where(out, np.clip(L, lo, hi), val)
        fixed = fixed | out
    return np.clip(L, lo, hi) * cmask


def evaluate(fr: Frame, alpha, afree, theta, L=None, jac: bool = True):
    """Residuals (and Kaufman variable-projection Jacobian in theta) of a batch.

    L None: lengths solved by bounded least squares (variable projection); else held.
    Returns dict: cost (B,), L (B, 2n), r (B, 12N), J (B, 12N, nN) when jac."""
    B, N, n = theta.shape
    R = rotations(alpha, theta, fr.Rb)
    A = design_matrix(R, afree)  # (B, N, 3, 2n)
    M = np.einsum("nij,bnjk->bnik", fr.S, A)
    cmask = np.concatenate([afree, np.ones((B, n), bool)], axis=1) & (fr.hi > fr.lo)[None]
    Mf = M.reshape(B, 3 * N, 2 * n)
    bb = np.broadcast_to(fr.bvec.reshape(1, 3 * N), (B, 3 * N))
    if L is None:
        L = solve_lengths(Mf, bb, cmask, fr.lo, fr.hi)
    rp = (Mf @ L[..., None])[..., 0] - bb  # (B, 3N)
    Rt = R[:, :, -1]
    ro = ((Rt - fr.Rd[None]).reshape(B, N, 9) * fr.W[None]).reshape(B, 9 * N)
    out = {"L": L, "rp": rp, "ro": ro, "cost": np.sum(rp**2, 1) + np.sum(ro**2, 1), "R": R, "A": A}
    if not jac:
        return out
    # origins o_0..o_{n-1} (world, minus t_b) and tool position
    contrib = A * L[:, None, None, :]  # (B, N, 3, 2n)
    step = contrib[..., :n] + contrib[..., n:]  # joint k's a_k X_k + d_k Z_{k-1}: (B, N, 3, n)
    o = np.concatenate([np.zeros((B, N, 3, 1)), np.cumsum(step, axis=3)], axis=3)  # (B, N, 3, n+1)
    p = o[..., -1]  # (B, N, 3)
    Zs = R[:, :, :-1, :, 2]  # (B, N, n, 3) omega_k
    dp = _cross(Zs, p[:, :, None, :] - np.swapaxes(o[..., :-1], 2, 3))  # (B, N, n, 3)
    Gp = np.einsum("nij,bnkj->bnik", fr.S, dp)  # (B, N, 3, n)
    dR = _cross(Zs[:, :, :, None, :], np.swapaxes(Rt, 2, 3)[:, :, None, :, :])  # (B,N,n,col,row)
    Jo_blk = np.swapaxes(dR, 3, 4).reshape(B, N, n, 9) * fr.W[None, :, None, :]  # (B, N, n, 9)
    # dense Jacobians (B, 3N, nN) and (B, 9N, nN)
    G = np.zeros((B, N, 3, N, n))
    Jo = np.zeros((B, N, 9, N, n))
    idx = np.arange(N)
    G[:, idx, :, idx, :] = np.moveaxis(Gp, 1, 0)
    Jo[:, idx, :, idx, :] = np.moveaxis(np.swapaxes(Jo_blk, 2, 3), 1, 0)
    G = G.reshape(B, 3 * N, N * n)
    Jo = Jo.reshape(B, 9 * N, N * n)
    out["Jp"], out["Jo"], out["Mf"], out["cmask"] = G, Jo, Mf, cmask
    return out


def project_out(Mf: np.ndarray, cmask: np.ndarray, L: np.ndarray, fr: Frame, G: np.ndarray) -> np.ndarray:
    """P_perp G with P the projector on the free (non-bound-active) columns of Mf."""
    act = cmask & (L > fr.lo + 1e-9) & (L < fr.hi - 1e-9)
    Mm = Mf * act[:, None, :]
    m = Mm.shape[2]
    H = np.swapaxes(Mm, 1, 2) @ Mm
    H = H + np.eye(m) * (~act[:, :, None] + 1e-9 * np.einsum("bii->b", H)[:, None, None] / m + 1e-9)
    X = np.linalg.solve(H, np.swapaxes(Mm, 1, 2) @ G)
    return G - Mm @ X


def lm(fr: Frame, alpha, afree, theta, iters: int = 25, L=None, mu0: float = 1e-2):
    """Levenberg-Marquardt on theta (lengths projected out unless L is given)."""
    B, N, n = theta.shape
    mu = np.full(B, mu0)
    ev = evaluate(fr, alpha, afree, theta, L)
    cost = ev["cost"]
    for _ in range(iters):
        Jp = ev["Jp"] if L is not None else project_out(ev["Mf"], ev["cmask"], ev["L"], fr, ev["Jp"])
        J = np.concatenate([Jp, ev["Jo"]], axis=1)
        r = np.concatenate([ev["rp"], ev["ro"]], axis=1)
        Jt = np.swapaxes(J, 1, 2)
        H = Jt @ J
        g = (Jt @ r[..., None])[..., 0]
        D = np.einsum("bii->bi", H) + 1e-9
        Hd = H + (mu[:, None] * D)[:, :, None] * np.eye(N * n)
        step = -np.linalg.solve(Hd, g[..., None])[..., 0]
        th_new = theta + step.reshape(B, N, n)
        ev_new = evaluate(fr, alpha, afree, th_new, L)
        ok = ev_new["cost"] < cost
        theta = np.where(ok[:, None, None], th_new, theta)
        mu = np.where(ok, mu / 3.0, mu * 4.0)
        cost = np.where(ok, ev_new["cost"], cost)
        ev = {k: (np.where(ok.reshape((B,) + (1,) * (v.ndim - 1)), ev_new[k], v) if isinstance(v, np.ndarray) and v.shape[:1] == (B,) else v)
              for k, v in ev.items()}
    theta = np.mod(theta + np.pi, 2 * np.pi) - np.pi
    return theta, ev["L"], cost


def normalized_errors(fr: Frame, task, alpha, afree, theta, L):
    """Per-item max normalized TSL error with the engine's tolerance model (B,)."""
    B, N, n = theta.shape
    R = rotations(alpha, theta, fr.Rb)
    A = design_matrix(R, afree)
    p = fr.tb + np.einsum("bnik,bk->bni", A, L)
    T = np.zeros((B * N, 4, 4))
    T[:, :3, :3] = R[:, :, -1].reshape(B * N, 3, 3)
    T[:, :3, 3] = p.reshape(B * N, 3)
    T[:, 3, 3] = 1
    tol = task.targets.tol
    e = np.array([np.maximum(*tol.normalized(Tb)).max() for Tb in T.reshape(B, N, 4, 4)])
    return e
