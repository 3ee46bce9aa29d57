"""Round a continuous design to the catalog by a first-order model of the re-solve.

A continuous design x* = (DH*, theta*) meets the task.  A catalog design DH* + Delta
(every twist on its grid, every length offered or 0) is checked by re-solving its joint
values with the DH table held.  To first order, at TSL j the normalized pose residual
(:meth:`engine.synthesis.objective.Evaluator.pose`: 1 on the tolerance's edge) after
that re-solve is

    rho_j(Delta) = M_j (r_j + G_j Delta),    M_j = I - J_j J_j^+

with r_j the residual at x*, G_j its Jacobian in the DH entries and J_j in theta_j (the
joint values of TSL j move only TSL j's rows, so the least-squares re-solve projects
onto the complement of J_j's range).  Every DH entry gets its two nearest grid values
(a twist on the port grid where its row's length a is non-zero, else on the slot grid),
every combination is scored by its worst predicted TSL error, and the best
:data:`TOP` are returned, nearest first, for an exact re-solve.  The model ignores the
clearances and is only first order in the twists, so it ranks; the exact check decides.

For n joints a row has up to 8 options (a, alpha, d), so 8^n combinations; above
:data:`MAX_COMBOS` the entries nearest their grid keep only their nearest value.
"""
from __future__ import annotations

import numpy as np

from modsynth.engine.modules.catalog import Catalog
from modsynth.engine.synthesis.objective import Evaluator, make_problem, pack
from modsynth.engine.task import Task
from modsynth.engine.tolerance import BOX

TOP = 6  # combinations returned (each costs the caller one exact re-solve)
MAX_COMBOS = 1 << 15  # combinations scored at most (a count, so the ranking is the same anywhere)
CHUNK = 4096  # combinations scored at once (memory: CHUNK x N x 12 floats)


def twist_grid(cat: Catalog, bounds_alpha, port: bool) -> np.ndarray:
    """Realizable twists [rad] within ``bounds_alpha``: the port grid (a != 0) or the slot grid."""
    tu = cat.twist_unit
    unit = np.radians(tu.port_step_deg if port else tu.slot_step_deg)
    lo, hi = bounds_alpha
    return unit * np.arange(np.ceil(lo / unit - 1e-9), np.floor(hi / unit + 1e-9) + 1)


def length_grid(cat: Catalog, bounds_len, col: int) -> np.ndarray:
    """Realizable lengths [m] for DH column ``col`` (0: a, 2: d) within bounds, 0 included."""
    off = cat.links.realizable("perpendicular" if col == 0 else "parallel")
    grid = np.concatenate([-off[::-1], [0.0], off])
    lo, hi = bounds_len
    return grid[(grid >= lo - 1e-12) & (grid <= hi + 1e-12)]


def _two_nearest(grid: np.ndarray, x: float) -> list[float]:
    order = np.argsort(np.abs(grid - x), kind="stable")[:2]
    return [float(grid[k]) for k in order]


def row_options(dh: np.ndarray, i: int, cat: Catalog, spec, keep: set[tuple[int, int]],
                fixed: np.ndarray | None = None) -> list[tuple[float, float, float]]:
    """The grid (a, alpha, d) options of DH row i: two values per entry ((i, c) in ``keep``:
    the nearest only), the twist on the grid its a calls for.  ``fixed`` (n, 3) bool: those
    entries keep their value, and a fixed row's length a stays zero or non-zero as it is
    (the twist's grid stays the same)."""
    b = spec.bounds

    def opts(c: int, grid: np.ndarray) -> list[float]:
        if fixed is not None and fixed[i, c]:
            return [float(dh[i, c])]
        return _two_nearest(grid, dh[i, c])[:1 if (i, c) in keep else 2]
    a_grid = length_grid(cat, b.a, 0)
    if fixed is not None and fixed[i, 1]:
        a_grid = a_grid[a_grid != 0.0] if dh[i, 0] != 0.0 else np.zeros(1)
    d_opts = opts(2, length_grid(cat, b.d, 2))
    out = []
    for a in opts(0, a_grid):
        out += [(a, al, d) for al in opts(1, twist_grid(cat, b.alpha, a != 0.0)) for d in d_opts]
    return list(dict.fromkeys(out))


def _thinned(dh: np.ndarray, cat: Catalog, spec, fixed: np.ndarray | None = None) -> list[list[tuple[float, float, float]]]:
    """Per row its options, the entries nearest their grid (in grid steps) thinned to one
    value until at most MAX_COMBOS combinations remain."""
    n = dh.shape[0]
    b = spec.bounds
    steps = {0: cat.links.step("perpendicular"), 2: cat.links.step("parallel"),
             1: np.radians(cat.twist_unit.slot_step_deg)}
    near = []
    for i in range(n):
        for c, grid in ((0, length_grid(cat, b.a, 0)), (1, twist_grid(cat, b.alpha, False)), (2, length_grid(cat, b.d, 2))):
            near.append((float(np.min(np.abs(grid - dh[i, c]))) / steps[c], i, c))
    keep: set[tuple[int, int]] = set()
    for _, i, c in sorted(near):
        opts = [row_options(dh, r, cat, spec, keep, fixed) for r in range(n)]
        if np.prod([len(o) for o in opts], dtype=float) <= MAX_COMBOS:
            return opts
        keep.add((i, c))
    return [row_options(dh, r, cat, spec, keep, fixed) for r in range(n)]


def linear_candidates(task: Task, dh: np.ndarray, theta: np.ndarray, top: int = TOP,
                      fixed: np.ndarray | None = None) -> list[tuple[np.ndarray, np.ndarray, float]]:
    """The ``top`` catalog tables nearest ``dh`` (n, 3) by the predicted worst TSL error
    of the re-solve from ``theta`` (N, n) (module doc): [(dh (n, 3), predicted theta (N, n)
    [rad], predicted worst normalized error)], best first."""
    dh = np.asarray(dh, dtype=float)
    theta = np.atleast_2d(np.asarray(theta, dtype=float))
    n, N = dh.shape[0], theta.shape[0]
    prob = make_problem(task, n)
    res, jac = Evaluator(prob).pose(pack(dh, theta))
    R = 12 + prob.tol.g_code.shape[1]  # rows per TSL (path continuity rows come after N R)
    r = res[:N * R].reshape(N, R)
    jac = jac[:N * R].reshape(N, R, -1)
    G = jac[:, :, :3 * n]  # (N, R, 3n) in x order: a (n), alpha (n), d (n)
    A, bvec, step = np.empty_like(G), np.empty_like(r), np.empty((N, n, R))
    for j in range(N):
        Jt = jac[j, :, 3 * n + j * n:3 * n + (j + 1) * n]
        pinv = np.linalg.pinv(Jt, rcond=1e-8)
        M = np.eye(R) - Jt @ pinv
        A[j], bvec[j] = M @ G[j], M @ r[j]
        step[j] = -pinv
    opts = [np.array(o) for o in _thinned(dh, task.catalog, task.spec, fixed)]  # per row (k_i, 3)
    x0 = np.concatenate([dh[:, 0], dh[:, 1], dh[:, 2]])
    box = prob.tol.p_kind == BOX
    combos = np.indices([len(o) for o in opts]).reshape(n, -1).T  # (C, n), in itertools.product order

    def deltas(idx: np.ndarray) -> np.ndarray:
        """(C, 3n) change of the x-ordered DH entries of the combinations idx (C, n)."""
        tables = np.stack([opts[i][idx[:, i]] for i in range(n)], axis=1)  # (C, n, 3)
        return np.concatenate([tables[:, :, 0], tables[:, :, 1], tables[:, :, 2]], axis=1) - x0
    scores = np.empty(len(combos))
    for s in range(0, len(combos), CHUNK):
        rho = bvec[None] + np.einsum("jrm,cm->cjr", A, deltas(combos[s:s + CHUNK]))  # (C, N, R)
        pos = np.where(box[None], np.abs(rho[:, :, :3]).max(axis=2), np.linalg.norm(rho[:, :, :3], axis=2))
        ori = np.linalg.norm(rho[:, :, 3:12], axis=2)
        scores[s:s + CHUNK] = np.maximum(pos, ori).max(axis=1)
    best = np.argsort(scores, kind="stable")[:top]
    out = []
    for k, delta in zip(best, deltas(combos[best])):
        table = np.stack([opts[i][combos[k, i]] for i in range(n)])
        th = theta + np.einsum("jir,jr->ji", step, r + np.einsum("jrm,m->jr", G, delta))
        out.append((table, th, float(scores[k])))
    return out
