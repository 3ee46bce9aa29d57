"""robot.srdf of the Table 2 arm on the paper case, re-checked with pinocchio."""
import io

import numpy as np
import yourdfpy

from tests.modules_helpers import paper_spec, table2_synthesis
from tests.srdf_reference import check_srdf
from worker import composition


def test_table2_srdf_loads_in_pinocchio_and_its_pairs_are_right(tmp_path):
    spec = paper_spec()
    comp = composition.compose_modules(spec, table2_synthesis())
    files = composition.export_artifacts(spec, comp)
    claimed = check_srdf(files["robot.srdf"], files["robot.urdf"], comp.as_built.theta,
                         tuple(spec.bounds.theta), spec.seed, tmp_path)
    robot = yourdfpy.URDF.load(io.StringIO(files["robot.urdf"]))
    shaped = [name for name, link in robot.link_map.items() if link.collisions]
    assert "Adjacent" in claimed.values() and "Never" in claimed.values()
    assert len(claimed) < len(shaped) * (len(shaped) - 1) // 2  # some pairs stay checked


def test_srdf_is_deterministic():
    spec = paper_spec()
    comp = composition.compose_modules(spec, table2_synthesis())
    a = composition.export_artifacts(spec, comp)["robot.srdf"]
    assert a == composition.export_artifacts(spec, comp)["robot.srdf"]
    assert a.count("<group_state ") == len(np.atleast_2d(comp.as_built.theta))
