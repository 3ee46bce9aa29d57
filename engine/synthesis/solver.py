"""The inner solves of one start: phase A (bounded Gauss-Newton on the pose residuals,
optionally with clearance hinges) and phase B (SLSQP with clearance constraints), over
the free entries z = x[free] of the design vector (:mod:`engine.synthesis.objective`).
"""
from __future__ import annotations

import time
from typing import Callable, Optional

import numpy as np
from scipy.optimize import least_squares, minimize

from modsynth.engine.synthesis.kinematics import is_full_turn
from modsynth.engine.synthesis.objective import Evaluator, Problem

HINGE_MARGIN = 0.002  # [m] extra clearance aimed at by phase A
FIXED_GRAD = 1e-9  # [m per unit of a free entry] a clearance gradient below this does not move


class PastDeadline(Exception):
    """Raised inside a solve at the deadline; the solve returns its latest point."""


class Solver:
    """Phase A / phase B solves over the free entries of the design vector.

    ``deadline`` (time.monotonic()) is checked at every evaluation: past it, a solve
    stops and returns the latest point it evaluated (one SLSQP solve of a large problem
    can take seconds, longer than a whole small ``time_limit_s``)."""

    def __init__(self, prob: Problem, free: np.ndarray, x_fixed: np.ndarray,
                 deadline: float = np.inf) -> None:
        self.prob, self.free, self.xf, self.deadline = prob, free, x_fixed, deadline
        self._last: Optional[np.ndarray] = None
        self.ev = Evaluator(prob)
        self.w_c = 1.0 / float(np.mean(prob.tol_p))
        # a joint whose range is a full turn is periodic: solve unbounded, then wrap
        lo, hi = prob.lo.copy(), prob.hi.copy()
        self.periodic = np.zeros(prob.nx, bool)
        th = slice(3 * prob.n, 3 * prob.n + prob.n * prob.N)  # the joint values (then any base entries)
        if is_full_turn(prob.lo[th.start], prob.hi[th.start]):
            self.periodic[th] = True
        if prob.nb and is_full_turn(prob.lo[-1], prob.hi[-1]):
            self.periodic[-1] = True  # the base's yaw
        lo[self.periodic], hi[self.periodic] = -np.inf, np.inf
        self.tick: Callable[[], None] = lambda: None  # called every solver iteration
        self.lo, self.hi = lo[free], hi[free]

    def wrap(self, z: np.ndarray) -> np.ndarray:
        """Bring periodic joint values back into their range."""
        per = self.periodic[self.free]
        lo = self.prob.lo[self.free][per]
        z = z.copy()
        z[per] = lo + np.mod(z[per] - lo, 2 * np.pi)
        return np.clip(z, self.prob.lo[self.free], self.prob.hi[self.free])

    def full(self, z: np.ndarray) -> np.ndarray:
        x = self.xf.copy()
        x[self.free] = z
        return x

    def _at(self, z: np.ndarray) -> np.ndarray:
        """The full vector of a point a solve evaluates; stops the solve past the deadline."""
        if time.monotonic() > self.deadline:
            raise PastDeadline
        self._last = z
        return self.full(z)

    def _hinge(self, z):
        x = self._at(z)
        r, J = self.ev.pose(x)
        g, G = self.ev.clearance(x)
        act = g < HINGE_MARGIN
        h = np.where(act, self.w_c * (HINGE_MARGIN - g), 0.0)
        H = -self.w_c * G * act[:, None]
        return np.concatenate([r, h]), np.concatenate([J, H])[:, self.free]

    def _pose(self, z):
        r, J = self.ev.pose(self._at(z))
        return r, J[:, self.free]

    def phase_a(self, z0: np.ndarray, hinge: bool, max_nfev: int = 60) -> np.ndarray:
        """Bounded Gauss-Newton on the pose residuals (plus clearance hinges if ``hinge``)."""
        fun = self._hinge if hinge else self._pose
        res = (lambda z: fun(z)[0]) if hinge else (lambda z: self.ev.residual(self._at(z)))
        return self._until_deadline(z0, lambda: least_squares(
            res, np.clip(z0, self.lo, self.hi), jac=lambda z: fun(z)[1], bounds=(self.lo, self.hi),
            method="trf", max_nfev=max_nfev, xtol=1e-10, ftol=1e-10, callback=lambda *_: self.tick()))

    def _until_deadline(self, z0: np.ndarray, solve: Callable[[], object]) -> np.ndarray:
        """``solve()``'s point, or the latest one evaluated when the deadline cut it short."""
        self._last = z0
        try:
            z = solve().x  # type: ignore[attr-defined]
        except PastDeadline:
            z = self._last
        return self.wrap(np.asarray(z, dtype=float))

    def phase_b(self, z0: np.ndarray, maxiter: int = 80) -> np.ndarray:
        ev, free = self.ev, self.free

        def f(z):
            r, J = ev.pose(self._at(z))
            return 0.5 * r @ r, J[:, free].T @ r

        cons = {"type": "ineq",
                "fun": lambda z: ev.clearance(self._at(z))[0],
                "jac": lambda z: ev.clearance(self._at(z))[1][:, free]}
        bounds = [(None if not np.isfinite(a) else a, None if not np.isfinite(b) else b)
                  for a, b in zip(self.lo, self.hi)]
        return self._until_deadline(z0, lambda: minimize(
            f, z0, jac=True, method="SLSQP", bounds=bounds, constraints=[cons],
            options={"maxiter": maxiter, "ftol": 1e-10}, callback=lambda *_: self.tick()))

    def merit(self, z: np.ndarray) -> float:
        """Badness of a start (0 when feasible by the solver's conservative measures)."""
        e = np.maximum(*self.ev.normalized_errors(self.full(z)))
        g, _ = self.ev.clearance(self.full(z))
        return float(np.sum(np.maximum(e - 1.0, 0.0)) + np.sum(np.maximum(-g, 0.0)) / self.prob.width)

    def pose_ok(self, z: np.ndarray) -> bool:
        """Every TSL within its position and orientation tolerance."""
        e = np.maximum(*self.ev.normalized_errors(self.full(z)))
        return bool(np.all(e <= 1.0))

    def clear(self, z: np.ndarray) -> bool:
        g, _ = self.ev.clearance(self.full(z))
        return bool(np.all(g >= 0.0))

    def fixable(self, z: np.ndarray) -> bool:
        """Whether every clearance short at z moves with some free entry (its gradient over
        them is not zero).  One that does not, e.g. a link pair whose distance the held DH
        table alone sets (a segment on the axis of the only joint between them), is short
        for every value of the free entries: SLSQP on such an infeasible problem ran its 80
        iterations (2 s at 5 joints and 6 poses) and ended where it began or farther off."""
        g, G = self.ev.clearance(self.full(z))
        short = g < 0.0
        return not np.any(short & (np.abs(G[:, self.free]).max(axis=1, initial=0.0) <= FIXED_GRAD))
