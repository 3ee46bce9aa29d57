"""The clearance constraints' analytic Jacobian (objective.Evaluator.clearance) against
central finite differences of the same constraints, on the paper case's boxes (link-box
and self pairs) at random designs; and kinematics.normal_velocities against the explicit
point velocities it avoids forming."""
import json

import numpy as np

from modsynth.engine.spec import TaskSpec
from modsynth.engine.synthesis.kinematics import normal_velocities, point_velocities
from modsynth.engine.synthesis.objective import Evaluator, make_problem
from modsynth.engine.task import prepare_task

PAPER = json.load(open("examples/paper_case.json"))


def test_normal_velocities_equal_the_projected_point_velocities():
    rng = np.random.default_rng(3)
    N, K, M = 3, 7, 12
    axis, point = rng.standard_normal((N, M, 3)), rng.standard_normal((N, M, 3))
    is_rot, p, normal = rng.random(M) > 0.5, rng.standard_normal((N, K, 3)), rng.standard_normal((N, K, 3))
    explicit = np.einsum("nkmc,nkc->nkm", point_velocities(axis, point, is_rot, p), normal)
    assert np.allclose(normal_velocities(axis, point, is_rot, p, normal), explicit, atol=1e-12)


def test_clearance_jacobian_matches_finite_differences():
    task = prepare_task(TaskSpec.model_validate(PAPER))
    rng = np.random.default_rng(0)
    checked = 0
    for n in (2, 3, 4):
        prob = make_problem(task, n)
        for _ in range(3):
            x = prob.lo + rng.random(prob.nx) * (prob.hi - prob.lo)
            g, J = Evaluator(prob).clearance(x)
            h = 1e-6
            fd = np.empty_like(J)
            for i in range(prob.nx):
                e = np.zeros(prob.nx)
                e[i] = h
                fd[:, i] = (Evaluator(prob).clearance(x + e)[0] - Evaluator(prob).clearance(x - e)[0]) / (2 * h)
            # rows whose witness point is unique: where the finite difference is smooth
            smooth = np.all(np.abs(fd) < 1e3, axis=1) & (g != 1.0)
            assert smooth.sum() > 0.9 * (g != 1.0).sum()
            err = np.abs(fd[smooth] - J[smooth]).max(axis=1)
            # a few rows may sit on a kink (the closest feature changes within h)
            assert np.mean(err < 1e-4) > 0.97, (n, np.sort(err)[-5:])
            checked += int(smooth.sum())
    assert checked > 1000
