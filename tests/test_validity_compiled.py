"""The compiled state check (pinocchio + coal) against the python-fcl reference validator.

Agreement on 10,000 random states each for the link boxes and for the as-built arm with
its module cylinders and SRDF pairs, and on a CoBRA mesh scene: the same valid/invalid
answer, or a difference only where the reference's exact clearance is within 1e-9 m of
the margin.  The compiled geometry placements are checked against the reference's poses.
"""
from __future__ import annotations

import json

import numpy as np
import pytest

from modsynth.engine.spec import TaskSpec
from tests.modules_helpers import ROOT, TABLE2_DH, paper_spec, table2_synthesis
from modsynth.engine.motion import validity_pin
from modsynth.engine.synthesis.collision import build_scene
from modsynth.engine.composition import compose_modules, disabled_pairs
from modsynth.engine.motion.task_motion import module_attachments, module_self_pairs
from modsynth.engine.task import base_matrix
from modsynth.engine.motion.validity import StateValidator
from modsynth.engine.task import prepare_task

pytestmark = pytest.mark.skipif(not validity_pin.available(), reason="pinocchio/coal not installed")


def _pair(spec, dh, attachments=(), pairs=()):
    scene = build_scene(spec)
    args = (dh, base_matrix(spec), spec.link_width, scene, spec.safety_margin, scene.names, attachments, pairs)
    return StateValidator(*args), StateValidator(*args, backend="fcl")


def _agree(fast: StateValidator, ref: StateValidator, Q: np.ndarray) -> np.ndarray:
    """Answers of both; every difference must sit within 1e-9 m of the margin."""
    got = fast.check_many(Q)
    want = ref.check_many(Q)
    for q in Q[got != want]:
        c = ref.clearance(q)
        assert c.contact is None and min(abs(c.obstacle - ref.margin), abs(c.self_ - ref.margin)) <= 1e-9, c
    return want


def test_link_boxes_agree_on_10000_random_states():
    spec = paper_spec()
    fast, ref = _pair(spec, TABLE2_DH)
    assert fast.compiled is not None and ref.compiled is None
    Q = np.random.default_rng(11).uniform(-np.pi, np.pi, (10_000, 3))
    want = _agree(fast, ref, Q)
    assert 0.1 < want.mean() < 0.95  # both answers are exercised
    assert fast.checks == len(Q)


def test_as_built_modules_and_srdf_pairs_agree_on_10000_random_states():
    spec = paper_spec()
    comp = compose_modules(prepare_task(spec), table2_synthesis())
    m = comp.as_built.mapping
    atts = module_attachments(m, comp.exported, comp.catalog, spec.link_width)
    pairs = module_self_pairs(prepare_task(spec), m, comp.exported, comp.catalog, disabled_pairs(prepare_task(spec), comp))
    assert atts and pairs
    fast, ref = _pair(spec, m.dh, atts, pairs)
    Q = np.random.default_rng(12).uniform(-np.pi, np.pi, (10_000, 3))
    want = _agree(fast, ref, Q)
    assert 0.1 < want.mean() < 0.95
    # the compiled FK puts every part where the reference's poses do
    for q in Q[:50]:
        rot, cen = ref.poses(q[None])
        W = fast.compiled.placements(q)
        for k, g in enumerate(ref.bodies):
            np.testing.assert_allclose(W[k, :3, :3], rot[0, g], atol=1e-12)
            np.testing.assert_allclose(W[k, :3, 3], cen[0, g], atol=1e-12)


def test_mesh_scene_agrees():
    spec = TaskSpec.model_validate(json.loads((ROOT / "examples/cobra_PTP_2.json").read_text()))
    dh = np.array([[0.0, np.pi / 2, 0.4], [0.6, 0.0, 0.0], [0.5, np.pi / 2, 0.0], [0.0, 0.0, 0.2]])
    fast, ref = _pair(spec, dh)
    Q = np.random.default_rng(13).uniform(-np.pi, np.pi, (2_000, 4))
    want = _agree(fast, ref, Q)
    assert 0.05 < want.mean() < 0.98


@pytest.mark.parametrize("gap", [1e-10, -1e-10, 2e-6, -2e-6])
def test_states_at_the_margin_go_to_the_reference(gap):
    """A face exactly ``gap`` off the margin: the compiled check leaves it to python-fcl."""
    spec = TaskSpec.model_validate({"task_locations": [{"position": [0.3, 0, 0]}], "safety_margin": 0.005,
                                    "obstacles": [{"type": "box", "size": [0.1, 0.1, 0.1],
                                                   "position": [0.15, 0.02 + 0.005 + gap + 0.05, 0.0]}]})
    fast, ref = _pair(spec, np.array([[0.3, 0.0, 0.0]]))
    assert fast.compiled.classify(np.zeros(1)) == validity_pin.AMBIGUOUS
    assert fast.is_valid(np.zeros(1)) == ref.is_valid(np.zeros(1))
