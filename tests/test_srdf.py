"""robot.srdf of the Table 2 arm on the paper case, re-checked with pinocchio."""
import io
import json

import numpy as np
import yourdfpy

from tests.modules_helpers import paper_spec, table2_synthesis
from tests.srdf_reference import check_srdf
from modsynth.engine.design_search import export_and_plan
from modsynth.engine import composition, pipeline
from modsynth.engine.task import prepare_task


def test_table2_srdf_loads_in_pinocchio_and_its_pairs_are_right(tmp_path):
    spec = paper_spec()
    comp = composition.compose_modules(prepare_task(spec), table2_synthesis())
    files = composition.export_artifacts(prepare_task(spec), comp)
    claimed = check_srdf(files["robot.srdf"], files["robot.urdf"], comp.as_built.theta,
                         tuple(spec.bounds.theta), spec.seed, tmp_path)
    robot = yourdfpy.URDF.load(io.StringIO(files["robot.urdf"]))
    shaped = [name for name, link in robot.link_map.items() if link.collisions]
    assert "Adjacent" in claimed.values() and "Never" in claimed.values()
    assert len(claimed) < len(shaped) * (len(shaped) - 1) // 2  # some pairs stay checked


def test_srdf_is_deterministic():
    spec = paper_spec()
    comp = composition.compose_modules(prepare_task(spec), table2_synthesis())
    a = composition.export_artifacts(prepare_task(spec), comp)["robot.srdf"]
    assert a == composition.export_artifacts(prepare_task(spec), comp)["robot.srdf"]
    assert a.count("<group_state ") == len(np.atleast_2d(comp.as_built.theta))


def test_srdf_states_follow_the_planned_tsl_joint_values(tmp_path):
    """When the planning stage re-solves a TSL (here: as-built joint values nudged off
    their TSL), the SRDF's tsl_k states are the values the paths start and end at."""
    spec = paper_spec()
    comp = composition.compose_modules(prepare_task(spec), table2_synthesis())
    comp.as_built.theta[1, 0] += 0.15  # TSL 1 now misses by centimetres
    result = dict(table2_synthesis())
    out = pipeline.DesignOutput(result=result)
    out.artifacts = export_and_plan(prepare_task(spec), result, comp, lambda f, m: None, lambda f, m: None)
    planned = np.array(result["planning"]["joint_values"])
    assert result["planning"]["tsl_notes"][1].startswith("re-solved by IK")
    assert not np.allclose(planned[1], comp.as_built.theta[1])
    check_srdf(out.artifacts["robot.srdf"], out.artifacts["robot.urdf"], planned,
               tuple(spec.bounds.theta), spec.seed, tmp_path)
    first = json.loads(out.artifacts["paths.json"])["segments"][0]["points"]
    np.testing.assert_allclose(first[-1]["q"], planned[1], atol=1e-9)
