"""Continuous designs a little off a buildable witness arm (tests/witness.py), for the
tests of the steps that bring a design back to the catalog grid."""
from __future__ import annotations

from typing import Iterator

import numpy as np

from modsynth.engine.modules.mapping import map_dh
from modsynth.engine.synthesis.objective import make_problem, pack, unpack
from modsynth.engine.synthesis.solver import Solver


def perturbed_designs(task, dh: np.ndarray, q: np.ndarray, count: int, seed: int, sd_length: float,
                      sd_twist: float) -> Iterator[tuple[np.ndarray, np.ndarray]]:
    """``count`` designs (dh (n, 3), theta (N, n)) that meet the task off the grid: the
    witness table ``dh`` perturbed (normal, ``sd_length`` [m] on a and d, ``sd_twist``
    [rad] on alpha), the pose re-solved from the witness's joint values ``q``."""
    n, N = dh.shape[0], q.shape[0]
    prob = make_problem(task, n)
    free = prob.lo < prob.hi
    rng = np.random.default_rng(seed)
    for _ in range(count):
        d = dh.copy()
        d[:, [0, 2]] = np.clip(d[:, [0, 2]] + rng.normal(0, sd_length, (n, 2)), 0.0, 0.5)
        d[:, 1] = np.clip(d[:, 1] + rng.normal(0, sd_twist, n), -np.pi / 2, np.pi / 2)
        solver = Solver(prob, free, pack(d, q))
        z = solver.phase_a(pack(d, q)[free], hinge=False)
        assert solver.pose_ok(z)  # a continuous design that meets the task, off the grid
        d1, th1 = unpack(solver.full(z), n, N)
        assert not np.allclose(map_dh(d1, task.catalog, task.spec.bounds).dh, d1)
        yield d1, th1
