"""TRAC-IK (the compiled ``pytracik`` library) for full-pose IK targets of a :class:`Chain`.

The chain is written as a URDF (:func:`tracik_urdf`) with joints whose limits span a
whole turn passed as continuous; an answer is wrapped back into the limits, checked by the
chain's FK against the tolerance norms (TRAC-IK bounds each twist component) and, if
outside, polished by a few Newton steps (:func:`polish`).  The solver functions take the
IK problem of :mod:`engine.motion.ik` (``prob``: its chain, target and ``errors``).
"""
from __future__ import annotations

import math
import time

import numpy as np

from modsynth.engine.motion.chain import Chain
from modsynth.engine.synthesis.kinematics import is_full_turn, rpy_from_matrix


def tracik_urdf(chain: Chain) -> str:
    """URDF text of ``chain`` from link ``base`` to link ``tip`` (TRAC-IK's input).

    Joint i sits at ``fixed[i]`` with its axis; joints whose limits span a whole turn
    are ``continuous`` (TRAC-IK then leaves them unbounded: no limit to get stuck at),
    the others ``revolute`` with their limits; ``fixed[n]`` is a fixed joint to ``tip``.
    The chain's base pose is not in the file (targets are moved into the base frame).
    """
    def origin(T):
        xyz = " ".join(repr(float(v)) for v in T[:3, 3])
        rpy = " ".join(repr(float(v)) for v in rpy_from_matrix(T[:3, :3]))
        return f'<origin xyz="{xyz}" rpy="{rpy}"/>'

    links = ["base"] + [f"l{i + 1}" for i in range(chain.n)] + ["tip"]
    out = ['<?xml version="1.0"?>', '<robot name="chain">'] + [f'<link name="{n}"/>' for n in links]
    for i in range(chain.n):
        axis = " ".join(repr(float(v)) for v in chain.axes[i])
        full = bool(is_full_turn(chain.lower[i], chain.upper[i]))
        lo, hi = float(chain.lower[i]), float(chain.upper[i])
        lim = "" if full else f'<limit lower="{lo!r}" upper="{hi!r}" effort="1" velocity="1"/>'
        out.append(f'<joint name="j{i + 1}" type="{"continuous" if full else "revolute"}">'
                   f'<parent link="{links[i]}"/><child link="{links[i + 1]}"/>{origin(chain.fixed[i])}'
                   f'<axis xyz="{axis}"/>{lim}</joint>')
    out.append(f'<joint name="tool" type="fixed"><parent link="{links[-2]}"/><child link="tip"/>'
               f'{origin(chain.fixed[-1])}</joint>')
    return "\n".join(out + ["</robot>"])


def tracik_available() -> bool:
    """Whether TRAC-IK (the ``pytracik`` wheel) can be imported on this platform."""
    try:
        import pytracik  # noqa: F401
    except ImportError:
        return False
    return True


def _solver(chain: Chain, timeout: float, epsilon: float):
    """The chain's TRAC-IK solver for one timeout [s] and epsilon, built once (Speed mode)."""
    import pytracik

    key = (round(timeout, 4), epsilon)
    cache = chain._tracik
    if key not in cache:
        if len(cache) >= 8:
            cache.pop(next(iter(cache)))
        cache[key] = pytracik.TRAC_IK("base", "tip", tracik_urdf(chain), max(key[0], 1e-4), epsilon,
                                      pytracik.SolveType.Speed)
    return cache[key]


def _quaternion(R: np.ndarray) -> tuple[float, float, float, float]:
    """(x, y, z, w) of a rotation matrix R (3, 3), Shepperd's method."""
    (m00, m01, m02), (m10, m11, m12), (m20, m21, m22) = R.tolist()
    tr = m00 + m11 + m22
    if tr > 0:
        s = 2.0 * math.sqrt(tr + 1.0)
        return (m21 - m12) / s, (m02 - m20) / s, (m10 - m01) / s, 0.25 * s
    if m00 > m11 and m00 > m22:
        s = 2.0 * math.sqrt(1.0 + m00 - m11 - m22)
        return 0.25 * s, (m01 + m10) / s, (m02 + m20) / s, (m21 - m12) / s
    if m11 > m22:
        s = 2.0 * math.sqrt(1.0 + m11 - m00 - m22)
        return (m01 + m10) / s, 0.25 * s, (m12 + m21) / s, (m02 - m20) / s
    s = 2.0 * math.sqrt(1.0 + m22 - m00 - m11)
    return (m02 + m20) / s, (m12 + m21) / s, 0.25 * s, (m10 - m01) / s


def _wrap_into(q: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """q (n,) with every joint whose range spans a whole turn moved by whole turns into it."""
    return np.where(is_full_turn(lo, hi), lo + np.mod(q - lo, 2.0 * np.pi), q)


def tracik_run(prob, q_seed: np.ndarray, ok, deadline: float, tolerances: tuple[float, float]):
    """One TRAC-IK call with the time left before ``deadline``: (q (n,), position error [m],
    orientation error [rad]) within tolerance, or None.

    TRAC-IK's epsilon bounds each twist component: min(tolerances) / sqrt(3), so that
    its answers meet the tolerances as norms; each answer is checked with TRAC-IK's FK
    (the same chain) against the norms and, if outside, polished by Newton steps
    (:func:`polish`)."""
    import pytracik

    chain = prob.chain
    left = deadline - time.perf_counter()
    if left <= 0:
        return None
    solver = _solver(chain, left, min(tolerances) / math.sqrt(3.0))
    Rb, ob = chain.base[:3, :3], chain.base[:3, 3]
    p = Rb.T @ (prob.p - ob)
    x, y, z, w = _quaternion(Rb.T @ prob.R)
    seed = np.clip(q_seed, chain.lower, chain.upper)
    r = pytracik.ik(solver, seed, float(p[0]), float(p[1]), float(p[2]), x, y, z, w)
    if r[0] < 0:
        return None
    q = _wrap_into(np.asarray(r[1:], dtype=float), chain.lower, chain.upper)
    T = pytracik.fk(solver, q)
    ep = float(np.linalg.norm(T[:3, 3] - p))
    cos = 0.5 * (float(np.einsum("ij,ij->", T[:3, :3], Rb.T @ prob.R)) - 1.0)
    eo = math.acos(min(1.0, max(-1.0, cos)))
    if ok(ep, eo):
        return q, ep, eo
    q = polish(prob, q, ok)
    ep, eo = prob.pose_errors(q)
    return (q, ep, eo) if ok(ep, eo) else None


def polish(prob: _Problem, q: np.ndarray, ok, steps: int = 4) -> np.ndarray:
    """Up to ``steps`` Newton (least-squares) steps from q (n,), clamped to the limits."""
    lo, hi = prob.chain.lower, prob.chain.upper
    for _ in range(steps):
        E, J, ep, eo = prob.errors(q[None])
        if ok(ep, eo)[0]:
            break
        q = np.clip(q + np.linalg.lstsq(J[0], E[0], rcond=None)[0], lo, hi)
    return q
