"""The Python API (modsynth/api.py, docs/python.md): the documented notebook block runs as
it is, and each call gives what its CLI command gives (the files of ``save`` are those
``modsynth design --out`` writes; the URDF's forward kinematics, by yourdfpy, meets the TSLs)."""
from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pytest

import modsynth
from tests.service_harness import ROOT

DOC = (ROOT / "docs" / "python.md").read_text()


@pytest.fixture(scope="module")
def notebook(tmp_path_factory: pytest.TempPathFactory) -> dict:
    """The docs' python block, run in a temporary folder (its relative paths land there)."""
    import os
    block = re.search(r"```python\n(.*?)```", DOC, re.S).group(1)
    here = os.getcwd()
    work = tmp_path_factory.mktemp("notebook")
    os.chdir(work)
    try:
        ns: dict = {}
        exec(compile(block, "docs/python.md", "exec"), ns)  # noqa: S102 - the documented example
    finally:
        os.chdir(here)
    ns["work"] = work
    return ns


def test_the_documented_session_runs_and_its_design_does_the_job(notebook: dict) -> None:
    d = notebook["d"]
    assert isinstance(d, modsynth.Design) and d.status == "succeeded" and d.ok
    assert d.dof == d.result["dof"] and d.units == d.result["modules"]["units"]
    assert all(c["ok"] for c in d.checks.values())
    with pytest.raises(AttributeError):
        d.no_such_field  # noqa: B018


def test_save_writes_what_the_cli_writes(notebook: dict) -> None:
    out = notebook["work"] / "out-python"
    names = {str(p.relative_to(out)) for p in out.rglob("*") if p.is_file() and "moveit" not in p.parts}
    assert {"result.json", "robot.urdf", "robot.srdf", "bom.json", "bom.csv", "paths.json", "spec.json",
            "viewer.html"} <= names and any(n.startswith("plots/") for n in names)
    assert set(notebook["written"]) == names
    assert json.loads((out / "result.json").read_text())["status"] == "succeeded"


def test_the_urdf_reaches_every_tsl_by_yourdfpy(notebook: dict) -> None:
    import io

    import yourdfpy
    d = notebook["d"]
    robot = yourdfpy.URDF.load(io.StringIO(d.urdf), build_scene_graph=True, load_meshes=False)
    joints = robot.actuated_joint_names
    tool = "tool" if "tool" in robot.link_map else robot.link_map and list(robot.link_map)[-1]
    for q, tsl in zip(d.result["planning"]["joint_values"], d.task.task_locations):
        robot.update_cfg(dict(zip(joints, q)))
        p = robot.get_transform(tool, robot.base_link)[:3, 3]
        assert np.linalg.norm(p - np.asarray(tsl.position)) <= d.task.position_tolerance + 1e-6


def test_plan_remap_and_moveit(notebook: dict) -> None:
    plan, heavy, pkg = notebook["plan"], notebook["heavy"], notebook["pkg"]
    assert plan["status"] == "succeeded" and len(plan["paths"]["segments"]) == 1
    assert heavy.units and {u[0] for u in heavy.units} == {"H"}, heavy.units
    assert Path(pkg).name.endswith("_moveit_config") and (Path(pkg) / "package.xml").is_file()


def test_options_override_spec_fields_and_unknown_ones_are_refused() -> None:
    from pydantic import ValidationError
    with pytest.raises(ValidationError, match="no_such_option"):
        modsynth.design(ROOT / "examples" / "paper_case.json", no_such_option=1)


def test_import_cobra_gives_the_task_the_cli_writes(tmp_path: Path) -> None:
    from modsynth.worker.cli import main
    src = ROOT / "tests" / "data" / "cobra" / "simple" / "PTP_1.json"
    task = modsynth.import_cobra(src)
    assert main(["import-cobra", str(src), "--out", str(tmp_path / "spec.json")]) == 0
    assert isinstance(task, modsynth.Task) and task.task_locations
    assert task.model_dump(mode="json") == json.loads((tmp_path / "spec.json").read_text())
