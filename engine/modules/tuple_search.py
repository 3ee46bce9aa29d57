"""Buildable designs by enumerating catalog twist tuples (variable projection over theta).

For a fixed twist tuple (alpha_i on the catalog grid, a_i held 0 where alpha_i is off
the port grid) the tool orientation depends on theta only and the tool position is
linear in the lengths L = (a, d).  Per TSL the orientation is met exactly along a curve
of joint values (one free joint sampled, two branches; :mod:`engine.modules.orientation_curves`), so the tuple's
fit is  min over L and over one sample per TSL of  sum_j ||S_j (A_j L - (p_j - t_b)) - c_j||^2,
found by alternating a global per-TSL choice (L fixed) with bounded linear least squares
(choices fixed) from several L starts.  The best tuples of each batch get a finer fit
with more starts; its distinct good starts are polished (Levenberg-Marquardt on theta with
L projected out, :mod:`engine.modules.projection`), their lengths rounded to the catalog (nearest and
floor/ceil variants), theta re-solved with the lengths held, and the designs within
tolerance checked exactly by the engine's ``evaluate_design`` (with per-TSL alternative
IK solutions where a link box collides).
"""
from __future__ import annotations

import itertools
import time
from contextlib import ExitStack
from typing import Callable, Iterator

import numpy as np

from modsynth.engine import parallel
from modsynth.engine.modules import orientation_curves as cv
from modsynth.engine.modules import projection as vc
from modsynth.engine.modules.mapping import map_dh
from modsynth.engine.synthesis.collision import exact_clearances
from modsynth.engine.synthesis.kinematics import forward_kinematics
from modsynth.engine.synthesis.link_model import segments
from modsynth.engine.synthesis.search import evaluate_design
from modsynth.engine.task import Task
from modsynth.engine.tolerance import GEODESIC

K_SAMPLES = 36  # free-joint samples per TSL (10 deg)
STARTS = 6  # L starts per tuple
ALT_ITERS = 6  # alternations per start
BATCH = 96  # tuples per batch
TOP = 2  # tuples of a batch given the fine fit
POLISH_GATE = 40.0  # coarse-fit cost below which a tuple may get the fine fit
K2 = 144  # free-joint samples of the fine fit
S2 = 48  # starts of the fine fit
GATE2 = 4.0  # fine-fit cost below which a start is polished
PER_TUPLE = 6  # distinct starts polished per tuple
MAX_TUPLES = 12288  # tuples visited per DoF (128 batches; a count, not a time)
RESIDUAL_DTYPE = np.float32  # of the fit's residual planes (Fitter._fit): half the memory traffic of float64


def twist_tuples(task, n: int) -> tuple[np.ndarray, np.ndarray]:
    """(alpha (T, n), afree (T, n)) catalog twist tuples, fewest off-port twists first.

    Per joint: a port value (a free in its bounds) or a slot value off the port grid (a = 0).
    For rows before the last with a = 0 the sign of alpha is a symmetry (theta_i, theta_i+1
    shifted by pi), so only alpha > 0 is kept there."""
    cat, b = task.catalog, task.bounds
    tu = cat.twist_unit
    lo, hi = b[1]
    port, slot = tu.grid(port=True), tu.grid(port=False)
    port = port[(port >= lo - 1e-9) & (port <= hi + 1e-9)]
    off = np.array([s for s in slot if np.min(np.abs(port - s)) > 1e-9 and lo - 1e-9 <= s <= hi + 1e-9])
    a_can_be_zero, a_can_be_nonzero = b[0, 0] <= 0.0 <= b[0, 1], b[0, 1] > 0
    per_joint = []
    for i in range(n):
        opts = [(float(p), True, 0) for p in port] if a_can_be_nonzero else []
        if a_can_be_zero:
            offs = off if i == n - 1 else off[off > 0]
            opts += [(float(s), False, 1) for s in offs]
        per_joint.append(opts)
    combos = list(itertools.product(*per_joint))
    combos.sort(key=lambda c: sum(o[2] for o in c))
    alpha = np.array([[o[0] for o in c] for c in combos])
    afree = np.array([[o[1] for o in c] for c in combos])
    return alpha, afree


class Fitter:
    """Per-task data of the discrete fit."""

    def __init__(self, task, n: int, k_samples: int = 0, starts: int = 0) -> None:
        self.task, self.n = task, n
        self.K, self.S = k_samples or K_SAMPLES, starts or STARTS
        self.fr = vc.frame_of(task, n)
        self.N = len(task.targets.position)
        self.Mrel = np.einsum("ji,njk->nik", task.base[:3, :3], task.targets.tol.ori_target)
        self.tf = np.linspace(-np.pi, np.pi, self.K, endpoint=False)
        self.has_ori = task.targets.has_orientation
        self.rng = np.random.default_rng([task.spec.seed, n, 7])  # reseeded per batch by the driver

    def samples(self, alpha: np.ndarray):
        """Orientation-exact joint values theta (T, N, P, n), valid (T, N, P), free joint (T,)."""
        n = self.n
        f = cv.free_joint(alpha) if n == 4 else np.zeros(len(alpha), int)
        th, slack = cv.curve_thetas(alpha, np.maximum(f, 0), self.Mrel, self.tf)
        valid = (slack >= 0) & (f >= 0)[:, None, None] if n == 4 else slack >= 0
        return th, valid, f

    def fit(self, alpha: np.ndarray, afree: np.ndarray):
        """Discrete fit of a batch of tuples: cost (T,), L (T, 2n), theta (T, N, n) of each
        tuple's best start (every start in ``self.all``); inf cost (not fitted) where some
        TSL's orientation is out of the tuple's reach."""
        th, valid, _ = self.samples(alpha)
        ok = np.all(valid.any(axis=2) | ~self.has_ori[None, :], axis=1)
        T = len(alpha)
        cost = np.full(T, np.inf)
        L = np.zeros((T, 2 * self.n))
        theta = np.zeros((T, self.N, self.n))
        self.all = (np.full((T, self.S), np.inf), np.zeros((T, self.S, 2 * self.n)), np.zeros((T, self.S, self.N, self.n)))
        if ok.any():
            c, l, t = self._fit(alpha[ok], afree[ok], th[ok], valid[ok])
            cost[ok], L[ok], theta[ok] = c, l, t
            for full, part in zip(self.all, self._all):
                full[ok] = part
        return cost, L, theta

    def _fit(self, alpha, afree, th, valid):
        n, N, fr = self.n, self.N, self.fr
        T, _, P, _ = th.shape
        A = vc.axes_matrix(alpha, th.reshape(T, N * P, n), fr.Rb, afree).reshape(T, N, P, 3, 2 * n)
        M = vc.weigh(fr.S, A)
        cm = np.concatenate([afree, np.ones((T, n), bool)], 1) & (fr.hi > fr.lo)[None]
        S = self.S
        L = self.rng.uniform(0, 0.3, (T, S, 2 * n)) * cm[:, None, :]
        L *= self.rng.random((T, S, 2 * n)) > 0.25
        # augmented [M | -b] so one matmul gives the residual; unreachable samples get a huge b;
        # coordinate-major rows (T, 3, N P), so the squared norm adds three contiguous planes.
        # The residual planes are float32 (RESIDUAL_DTYPE): they only choose a sample per TSL and
        # rank the starts (normalized residuals of order 1 against b of order 100, 1 cm tolerances
        # at 1 m, leave 5 digits); the lengths are solved in float64
        bv = np.where(valid[..., None], fr.bvec[None, :, None, :], 1e3)  # (T, N, P, 3)
        Maug = np.concatenate([M, -bv[..., None]], axis=4).transpose(0, 3, 1, 2, 4).reshape(
            T, 3 * N * P, 2 * n + 1).astype(RESIDUAL_DTYPE)
        one = np.ones((T, S, 1))
        ar, aj = np.arange(T)[:, None, None], np.arange(N)[None, :, None]
        K = P // 2
        for it in range(ALT_ITERS + 1):
            pred = (Maug @ np.swapaxes(np.concatenate([L, one], 2).astype(RESIDUAL_DTYPE), 1, 2)).reshape(
                T, 3, N, P, S)
            pred *= pred
            res = pred[:, 0] + pred[:, 1]
            res += pred[:, 2]  # (T, N, P, S)
            choice = np.argmin(res, axis=2)  # (T, N, S)
            # parabolic refinement along the curve (same branch, neighbouring samples)
            br, kk = choice // K, choice % K
            cm_, cp_ = br * K + (kk - 1) % K, br * K + (kk + 1) % K
            aS = np.arange(S)[None, None, :]
            r0, rm, rp = res[ar, aj, choice, aS], res[ar, aj, cm_, aS], res[ar, aj, cp_, aS]
            den = rm - 2 * r0 + rp
            okp = (den > 1e-12) & (rm < 1e5) & (rp < 1e5) & (K > 2)
            delta = np.where(okp, np.clip(0.5 * (rm - rp) / np.where(okp, den, 1.0), -1.0, 1.0), 0.0)
            best = np.maximum(r0 - 0.25 * (rm - rp) * delta, 0.0)  # (T, N, S)
            cost = best.sum(1)  # (T, S)
            if it == ALT_ITERS:
                break
            idx, im, ip = (v.transpose(0, 2, 1) for v in (choice, cm_, cp_))  # (T, S, N)
            tt, jj = np.arange(T)[:, None, None], np.arange(N)[None, None, :]
            M0, Mm, Mp = M[tt, jj, idx], M[tt, jj, im], M[tt, jj, ip]  # (T, S, N, 3, 2n)
            d = delta.transpose(0, 2, 1)[..., None, None]
            Mc = M0 + d * 0.5 * (Mp - Mm) + 0.5 * d * d * (Mp - 2 * M0 + Mm)
            Lf = vc.solve_lengths(Mc.reshape(T * S, 3 * N, 2 * n), np.broadcast_to(fr.bvec.ravel(), (T * S, 3 * N)),
                                  np.repeat(cm, S, 0), fr.lo, fr.hi)
            L = Lf.reshape(T, S, 2 * n)
        # joint values of every start, interpolated like the cost: (T, S, N, n)
        tt, jj = np.arange(T)[:, None, None], np.arange(N)[None, :, None]
        t0, tm, tp = th[tt, jj, choice], th[tt, jj, cm_], th[tt, jj, cp_]  # (T, N, S, n)
        wrap = lambda x: np.mod(x + np.pi, 2 * np.pi) - np.pi
        dm, dp = wrap(tm - t0), wrap(tp - t0)
        dl = delta[..., None]
        theta = (t0 + dl * 0.5 * (dp - dm) + 0.5 * dl * dl * (dp + dm)).transpose(0, 2, 1, 3)
        self._all = (cost, L, theta)
        sbest = np.argmin(cost, 1)
        ar = np.arange(T)
        return cost[ar, sbest], L[ar, sbest], theta[ar, sbest]


def _snap_lengths(L: np.ndarray, task, n: int) -> np.ndarray:
    """Nearest catalog lengths (map_dh's rule) of a length vector (2n,)."""
    dh = np.c_[L[:n], np.zeros(n), L[n:]]
    m = map_dh(dh, task.catalog, task.spec.bounds)
    return np.r_[m.dh[:, 0], m.dh[:, 2]]


def polish(fit: Fitter, alpha: np.ndarray, afree: np.ndarray, theta: np.ndarray, roundings: int = 3):
    """LM with L projected out; then per design the nearest catalog lengths and up to
    2^roundings floor/ceil variants of the most ambiguous ones, theta re-solved with the
    lengths held.  Returns dh (B, n, 3), theta (B, N, n), err (B,) (max normalized TSL error)
    of each design's best rounding, and the continuous cost (B,)."""
    n, fr, task = fit.n, fit.fr, fit.task
    B = len(alpha)
    th, L, cost = vc.lm(fr, alpha, afree, theta, iters=25)
    links = task.catalog.links
    step = min(links.step("parallel"), links.step("perpendicular"))
    cands, owner = [], []
    for b in range(B):
        base = _snap_lengths(L[b], task, n)
        frac = np.abs(L[b] - base) / step  # 0 .. 0.5
        amb = [i for i in np.argsort(-frac)[:roundings] if frac[i] > 0.2]
        for bits in itertools.product((0, 1), repeat=len(amb)):
            v = base.copy()
            for i, bit in zip(amb, bits):
                if bit:
                    v[i] = base[i] + np.sign(L[b, i] - base[i]) * step
            cands.append(_snap_lengths(v, task, n))
            owner.append(b)
    Ls, owner = np.array(cands), np.array(owner)
    al, af = alpha[owner], (Ls[:, :n] != 0) | afree[owner]
    th2, _, _ = vc.lm(fr, al, af, th[owner], iters=25, L=Ls)
    err = vc.normalized_errors(fr, task, al, af, th2, Ls)
    best = np.array([np.where(owner == b)[0][np.argmin(err[owner == b])] for b in range(B)])
    dh = np.stack([Ls[best, :n], alpha, Ls[best, n:]], axis=2)
    return dh, th2[best], err[best], cost


def _sub(fr: vc.Frame, j: int) -> vc.Frame:
    """The frame data of TSL j alone."""
    return vc.Frame(fr.Rb, fr.tb, fr.S[j:j + 1], fr.bvec[j:j + 1], fr.Rd[j:j + 1], fr.W[j:j + 1], fr.lo, fr.hi)


def per_tsl_ik(fit: Fitter, dh: np.ndarray, theta: np.ndarray, per: int = 8) -> np.ndarray | None:
    """Joint values (N, n) of the fixed design dh (n, 3) meeting every TSL within tolerance
    with clear link boxes (exact check), each TSL chosen among its IK solutions (local
    minima along the orientation curve, polished); ``theta`` (N, n) is tried first.
    None when some TSL has no such solution; per TSL the one nearest the TSL is taken."""
    task, n, N, fr = fit.task, fit.n, fit.N, fit.fr
    alpha, L = dh[None, :, 1], np.r_[dh[:, 0], dh[:, 2]]
    af = dh[None, :, 0] != 0
    th, valid, _ = fit.samples(alpha)  # (1, N, P, n)
    P = th.shape[2]
    A = vc.axes_matrix(alpha, th.reshape(1, N * P, n), fr.Rb, af).reshape(N, P, 3, 2 * n)
    M = vc.weigh(fr.S, A[None])[0]
    res = np.sum((M @ L - fr.bvec[:, None, :]) ** 2, axis=2)
    res = np.where(valid[0], res, np.inf)
    K = P // 2
    rr = res.reshape(N, 2, K)
    locmin = (rr <= np.roll(rr, 1, 2)) & (rr <= np.roll(rr, -1, 2))
    score = np.where(locmin, rr, np.inf).reshape(N, P)
    spec, scene, tol = task.spec, task.scene, task.targets.tol
    out = np.empty((N, n))
    for j in range(N):
        ks = [k for k in np.argsort(score[j])[:per] if np.isfinite(score[j, k]) and score[j, k] < 50.0]
        starts = np.concatenate([theta[j][None], th[0, j, ks]])  # (C, n)
        C = len(starts)
        sj = _sub(fr, j)
        tj, _, _ = vc.lm(sj, np.repeat(alpha, C, 0), np.repeat(af, C, 0), starts[:, None, :], iters=25,
                         L=np.repeat(L[None], C, 0))
        tj = tj[:, 0]
        R = vc.rotations(np.repeat(alpha, C, 0), tj[:, None, :], fr.Rb)[:, 0, -1]
        p = fr.tb + np.einsum("bik,k->bi", vc.design_matrix(vc.rotations(np.repeat(alpha, C, 0), tj[:, None, :], fr.Rb),
                                                            np.repeat(af, C, 0))[:, 0], L)
        T = np.tile(np.eye(4), (C, 1, 1))
        T[:, :3, :3], T[:, :3, 3] = R, p
        e_p, e_o = tol.at(j).tile(C).normalized(T)
        good = np.where(np.maximum(e_p, e_o) <= 0.98)[0]
        if good.size == 0:
            return None
        frames = forward_kinematics(dh, tj[good], task.base)
        obst, selfc = exact_clearances(segments(dh, frames), spec.link_width, scene)
        mo = np.where(np.isfinite(obst), obst, np.inf).reshape(len(good), -1).min(1) if obst.size else np.full(len(good), np.inf)
        ms = selfc.min(1) if selfc.size else np.full(len(good), np.inf)
        clear = np.minimum(mo, ms)
        if clear.max() < spec.safety_margin:
            return None
        pref = -np.maximum(e_p, e_o)[good]
        out[j] = tj[good[np.argmax(np.where(clear >= spec.safety_margin, pref, -np.inf))]]
    return out


def _batch(fit: Fitter, fine: Fitter, al: np.ndarray, af: np.ndarray, key: int) -> tuple[list, dict]:
    """Coarse fit of a batch of tuples, fine fit of its best TOP, polish and rounding of
    their distinct good starts.  Returns ([(err, dh (n, 3), theta (N, n))] with err <= 1,
    best first, and timings).  Seeded by ``key`` (the batch's first tuple index), so a
    batch gives the same designs in any process."""
    clock, st = time.monotonic, {"tuples": len(al), "fine": 0, "polished": 0}
    seed = [fit.task.spec.seed, fit.n, 7, key]
    fit.rng, fine.rng = np.random.default_rng(seed + [0]), np.random.default_rng(seed + [1])
    t0 = clock()
    cost, _, _ = fit.fit(al, af)
    st["t_coarse"] = clock() - t0
    parallel.check_abort()
    order = np.argsort(cost)[:TOP]
    order = order[cost[order] < POLISH_GATE]
    if order.size == 0:
        return [], st
    t0 = clock()
    fine.fit(al[order], af[order])
    st["t_fine"], st["fine"] = clock() - t0, len(order)
    parallel.check_abort()
    c2, L2, th2 = fine.all  # (t, S2), (t, S2, 2n), (t, S2, N, n)
    picks = []
    for t in range(len(order)):
        uniq: dict[bytes, int] = {}
        for k in np.argsort(c2[t]):
            if c2[t, k] > GATE2 or len(uniq) >= PER_TUPLE:
                break
            uniq.setdefault(np.round(L2[t, k] / 0.005).tobytes(), k)
        picks += [(t, k) for k in uniq.values()]
    if not picks:
        return [], st
    ti, ki = np.array(picks).T
    t0 = clock()
    dh, th3, err, _ = polish(fine, al[order][ti], af[order][ti], th2[ti, ki])
    st["t_polish"], st["polished"] = clock() - t0, len(picks)
    return [(float(err[k]), dh[k], th3[k]) for k in np.argsort(err) if err[k] <= 1.0], st


_FITTERS: dict = {}  # n -> (task, coarse and fine Fitters, twist tuples) of the task last fitted here


def _fitters(task: Task, n: int) -> tuple[Fitter, Fitter, tuple[np.ndarray, np.ndarray]]:
    """(coarse Fitter, fine Fitter, :func:`twist_tuples`) of ``task`` at n joints, made once
    per process and task."""
    if n not in _FITTERS or _FITTERS[n][0] is not task:
        _FITTERS.clear()
        _FITTERS[n] = (task, Fitter(task, n), Fitter(task, n, K2, S2), twist_tuples(task, n))
    return _FITTERS[n][1:]


def _batch_item(n: int, start: int, stop: int, deadline: float) -> tuple[list, dict]:
    """One batch of :func:`tuple_designs` as a work item on the inherited task
    (:mod:`engine.parallel`): tuples ``start:stop`` of :func:`twist_tuples`."""
    fit, fine, (alpha, afree) = _fitters(parallel.inherited("task"), n)
    if time.monotonic() > deadline:
        return [], {"tuples": 0}
    return _batch(fit, fine, alpha[start:stop], afree[start:stop], start)


def tuple_designs(task: Task, n: int, deadline: float, stats: dict | None = None,
                  max_tuples: int | None = None, progress: Callable[[float, str], None] | None = None,
                  executor=None) -> Iterator[tuple[np.ndarray, np.ndarray, dict]]:
    """Yield (dh (n, 3), theta (N, n), evaluation) of snapped catalog designs that meet the
    task (``evaluate_design`` feasible; the evaluation carries ``dh`` and ``joint_values``
    like ``refine_design``'s), until ``deadline`` (time.monotonic()) or the tuples run out.

    Tuples go in batches of BATCH (fewest off-port twists first, :func:`twist_tuples`);
    per batch, :func:`_batch` (seeded by the batch, so the designs do not depend on the
    machine load: at most ``max_tuples`` (default :data:`MAX_TUPLES`) tuples are visited,
    a count, and the deadline only cuts that short); a design that misses clearance at its
    joint values gets per-TSL alternative IK solutions (:func:`per_tsl_ik`).  ``progress``
    gets the fraction of the tuples fitted and a message after each batch (a job's cancel
    is checked there).  The batches run on ``executor`` (:func:`engine.parallel.ordered_map`, each a work item on the inherited
    task; None: inline), taken in batch order, so the designs yielded do not depend on it."""
    if n not in (3, 4) or not np.all(task.targets.tol.o_kind == GEODESIC):
        return  # the orientation curves need n = 3 or 4 and a full orientation at every TSL
    _, fine, (alpha, _) = _fitters(task, n)
    st = stats if stats is not None else {}
    for k in ("tuples", "fine", "polished", "checked", "t_coarse", "t_fine", "t_polish", "t_check"):
        st[k] = 0
    limit = min(len(alpha), MAX_TUPLES if max_tuples is None else max_tuples)
    items = ((n, s, min(s + BATCH, limit), deadline) for s in range(0, limit, BATCH))
    with ExitStack() as stack:
        if executor is None:
            executor = stack.enter_context(parallel.executor_for({"task": task}, 1))
        yield from _designs(task, fine, parallel.ordered_map(executor, _batch_item, items), st, limit,
                            deadline, progress)


def _designs(task: Task, fine: Fitter, results, st: dict, limit: int, deadline: float, progress):
    """The designs of the batch ``results`` (in order) that meet the task (:func:`tuple_designs`)."""
    cat, spec = task.catalog, task.spec
    seen: set[bytes] = set()
    for cands, bst in results:
        for k, v in bst.items():
            st[k] += v
        if progress is not None:
            progress(st["tuples"] / max(limit, 1),
                     f"{st['tuples']}/{limit} twist tuples fitted, {st['checked']} designs evaluated")
        if time.monotonic() > deadline:
            return
        for _, dh, th in cands:
            if time.monotonic() > deadline:
                return
            m = map_dh(dh, cat, spec.bounds)
            key = np.round(m.dh, 9).tobytes()
            if key in seen:
                continue
            seen.add(key)
            t0 = time.monotonic()
            st["checked"] += 1
            ev = evaluate_design(task, m.dh, th)
            if not ev["reach_violations"] and ev["clearance_violations"]:
                alt = per_tsl_ik(fine, m.dh, th)
                if alt is not None:
                    ev2 = evaluate_design(task, m.dh, alt)
                    if ev2["feasible"] or not ev["feasible"]:
                        th, ev = alt, ev2
            st["t_check"] += time.monotonic() - t0
            if ev["feasible"]:
                ev["dh"], ev["joint_values"] = m.dh.tolist(), np.asarray(th).tolist()
                yield m.dh, np.asarray(th, dtype=float), ev
