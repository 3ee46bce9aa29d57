"""The modsynth CLI as a real subprocess: exit codes, result.json, progress on stderr."""
import json
import subprocess
import sys

import pytest
from tests.service_harness import DESIGN_RUN_S


def run(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", "worker.cli", *args], capture_output=True, text=True,
                          timeout=DESIGN_RUN_S, cwd=cwd)


def test_design_paper_case_exit_0(paper_cli):
    # the session's one real `modsynth design examples/paper_case.json --out OUT` (tests/conftest.py)
    assert paper_cli.returncode == 0, paper_cli.stderr
    r = json.loads((paper_cli.out / "result.json").read_text())
    assert r["status"] == "succeeded" and r["dof"] <= 3
    assert "[search" in paper_cli.stderr and "%]" in paper_cli.stderr  # progress


def test_design_infeasible_exit_1_writes_reason(tmp_path):
    spec = tmp_path / "far.json"
    spec.write_text(json.dumps({"task_locations": [{"position": [10.0, 0, 0]}]}))
    p = run("design", str(spec), "--out", str(tmp_path / "out"))
    assert p.returncode == 1, p.stderr
    r = json.loads((tmp_path / "out" / "result.json").read_text())
    assert r["status"] == "infeasible" and "10.000 m" in r["reason"]


@pytest.mark.parametrize("body, field", [
    ({"task_locations": []}, "task_locations"),
    ({"task_locations": [{"position": [0.1, 0, 0]}], "bounds": {"d": [0.4, 0.1]}}, "bounds.d"),
    ({"task_locations": [{"position": [0.1, 0, 0]}], "dof_candidates": [4, 3]}, "dof_candidates"),
])
def test_design_invalid_exit_2_names_field(tmp_path, body, field):
    spec = tmp_path / "bad.json"
    spec.write_text(json.dumps(body))
    p = run("design", str(spec), "--out", str(tmp_path / "out"))
    assert p.returncode == 2
    assert field in p.stderr
    assert not (tmp_path / "out" / "result.json").exists()


def test_design_unparseable_and_missing_exit_2(tmp_path):
    bad = tmp_path / "x.json"
    bad.write_text("{not json")
    assert run("design", str(bad), "--out", str(tmp_path)).returncode == 2
    assert run("design", str(tmp_path / "nope.json"), "--out", str(tmp_path)).returncode == 2
    assert run("design").returncode == 2  # usage
    p = run("design", str(tmp_path), "--out", str(tmp_path / "o"))  # a directory as the spec
    assert p.returncode == 2 and "cannot be read" in p.stderr and "Traceback" not in p.stderr
    (tmp_path / "afile").write_text("x")
    p = run("design", "examples/paper_case.json", "--out", str(tmp_path / "afile"))  # a file as --out
    assert p.returncode == 2 and "--out" in p.stderr and "Traceback" not in p.stderr
