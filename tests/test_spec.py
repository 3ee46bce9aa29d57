"""Task spec validation: every bad input names its field."""
import json
import math

import pytest
from pydantic import ValidationError

from modsynth.engine.spec import MAX_OBSTACLES, MAX_TASK_LOCATIONS, TaskSpec, format_validation_error


def base():
    return {"task_locations": [{"position": [0.3, 0.0, 0.3]}]}


def err(d) -> str:
    with pytest.raises(ValidationError) as e:
        TaskSpec.model_validate(d)
    return format_validation_error(e.value)


def test_defaults():
    s = TaskSpec.model_validate(base())
    assert s.dof_candidates == [2, 3, 4, 5, 6, 7, 8]
    assert s.position_tolerance == 0.01 and s.orientation_tolerance == 0.0175
    assert s.base_pose.position == [0, 0, 0] and s.base_pose.rpy == [0, 0, 0]
    assert s.tolerances() == ([0.01], [0.0175])


def test_examples_validate():
    for f in ("paper_case", "cobra_PTP_2", "cobra_PTP_3"):
        TaskSpec.model_validate(json.load(open(f"examples/{f}.json")))


@pytest.mark.parametrize("mutate, field", [
    (lambda d: d.update(task_locations=[]), "task_locations"),
    (lambda d: d["task_locations"][0].update(position=[math.nan, 0, 0]), "task_locations.0.position"),
    (lambda d: d["task_locations"][0].update(position=[math.inf, 0, 0]), "task_locations.0.position"),
    (lambda d: d.update(obstacles=[{"type": "box", "size": [0.1, -0.1, 0.1]}]), "obstacles.0.box.size"),
    (lambda d: d.update(bounds={"a": [0.5, 0.1]}), "bounds.a"),
    (lambda d: d.update(dof_candidates=[3, 2]), "dof_candidates"),
    (lambda d: d.update(dof_candidates=[2, 2, 3]), "dof_candidates"),
    (lambda d: d.update(dof_candidates=[0, 2]), "dof_candidates"),
    (lambda d: d.update(obstacles=[{"type": "mesh", "vertices": [[0, 0, 0], [1, 0, 0], [0, 1, 0]],
                                     "faces": [[0, 1, 3]]}]), "obstacles.0.mesh"),
    (lambda d: d.update(task_locations=[{"position": [0, 0, 0.1]}] * (MAX_TASK_LOCATIONS + 1)), "task_locations"),
    (lambda d: d.update(obstacles=[{"type": "box", "size": [0.1] * 3}] * (MAX_OBSTACLES + 1)), "obstacles"),
    (lambda d: d.update(link_width=-0.01), "link_width"),
    (lambda d: d.update(safety_margin=math.nan), "safety_margin"),
    (lambda d: d["task_locations"][0].update(position_tolerance=0), "task_locations.0.position_tolerance"),
    (lambda d: d.update(colour="red"), "colour"),
])
def test_bad_input_names_field(mutate, field):
    d = base()
    mutate(d)
    msg = err(d)
    assert msg.split(":")[0].startswith(field), msg


def test_too_many_tsl_obstacle_pairs():
    d = {"task_locations": [{"position": [0, 0, 0.1]}] * 50,
         "obstacles": [{"type": "box", "size": [0.1] * 3}] * 41}
    assert "obstacles: 50 task locations x 41 obstacles" in err(d)


def test_dof_beyond_what_the_catalog_can_build():
    d = dict(base(), dof_candidates=[3, 9])
    assert "dof_candidates: at most 8 joints" in err(d)
    d = dict(base(), dof_candidates=[3, 9], catalog={"actuators": {"H": {"epsilon": 4}}})
    TaskSpec.model_validate(d)  # a Heavy variant that carries 5 in series allows 9


def test_faces_message_names_the_vertex():
    d = base()
    d["obstacles"] = [{"type": "mesh", "vertices": [[0, 0, 0], [1, 0, 0], [0, 1, 0]], "faces": [[0, 1, 7]]}]
    assert "faces[0] indexes vertex 7" in err(d)


def test_planning_options():
    d = base()
    d["planning"] = {"planner": "FooPlanner"}
    assert err(d).startswith("planning.planner")
    d["planning"] = {"acceleration_limit": 0}
    assert err(d).startswith("planning.acceleration_limit")
    s = TaskSpec.model_validate(dict(base(), planning={"planner": "PRM"}))
    assert s.planning.planner == "PRM" and s.planning.time_budget_s == 5.0


def test_selection_criterion():
    assert TaskSpec.model_validate(base()).selection == "mass"
    assert TaskSpec.model_validate(dict(base(), selection="energy")).selection == "energy"
    assert err(dict(base(), selection="torque")).startswith("selection")


def test_mesh_size_limits_name_the_field():
    from modsynth.engine.spec import MAX_MESH_FACES, MAX_MESH_VERTICES
    tri = [[0, 0, 0], [1, 0, 0], [0, 1, 0]]
    d = dict(base(), obstacles=[{"type": "mesh", "vertices": tri * (MAX_MESH_VERTICES // 3 + 1), "faces": [[0, 1, 2]]}])
    assert err(d).startswith("obstacles.0.mesh.vertices"), err(d)[:200]
    d = dict(base(), obstacles=[{"type": "mesh", "vertices": tri, "faces": [[0, 1, 2]] * (MAX_MESH_FACES + 1)}])
    assert err(d).startswith("obstacles.0.mesh.faces"), err(d)[:200]
    d = dict(base(), obstacles=[{"type": "mesh", "vertices": tri, "faces": [[0, 1, 7]]}])
    assert err(d).startswith("obstacles.0.mesh.faces: faces[0] indexes vertex 7"), err(d)
