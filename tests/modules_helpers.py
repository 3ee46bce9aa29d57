"""Shared inputs of the module-composition tests: the paper's Table 2 arm on its task."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from modsynth.engine.spec import TaskSpec

ROOT = Path(__file__).resolve().parents[1]

# the paper's Table 2: rows (a [m], alpha [rad], d [m]); theta[j] = joint values at TSL j
TABLE2_DH = np.array([[0.0, 1.0367, 0.25], [0.3, 1.0624, 0.0], [0.3, 0.0, 0.0]])
TABLE2_THETA = np.array([[2.6063, 2.1362, 1.7242], [2.336, 2.8469, 2.0784], [1.4483, 0.2030, 0.6573]]).T.copy()


def paper_spec(**changes) -> TaskSpec:
    """examples/paper_case.json with top-level fields replaced."""
    raw = json.loads((ROOT / "examples" / "paper_case.json").read_text())
    raw.update(changes)
    return TaskSpec.model_validate(raw)


def table2_synthesis() -> dict:
    """A synthesis result dict carrying the Table 2 arm (as the engine would report it)."""
    return {"status": "succeeded", "dof": 3,
            "dh": [{"a": a, "alpha": al, "d": d} for a, al, d in TABLE2_DH.tolist()],
            "joint_values": TABLE2_THETA.tolist()}


def dh_chain(dh, q, base=np.eye(4)) -> np.ndarray:
    """Frames (n + 1, 4, 4) of the standard DH chain, written out independently."""
    F = [np.asarray(base, float)]
    for (a, al, d), th in zip(dh, q):
        ct, st, ca, sa = np.cos(th), np.sin(th), np.cos(al), np.sin(al)
        F.append(F[-1] @ np.array([[ct, -st * ca, st * sa, a * ct], [st, ct * ca, -ct * sa, a * st],
                                   [0.0, sa, ca, d], [0.0, 0.0, 0.0, 1.0]]))
    return np.array(F)


def pin_q(model, theta) -> np.ndarray:
    """Pinocchio configuration of joint angles theta (n,) [rad]: a continuous joint
    (nq = 2) takes (cos, sin), a revolute one the angle."""
    q = []
    for j, th in zip(model.joints[1:], theta):
        q += [np.cos(th), np.sin(th)] if j.nq == 2 else [th]
    return np.array(q)
