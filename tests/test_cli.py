"""The modsynth CLI as a real subprocess: exit codes, result.json, progress on stderr."""
import json
import re
import subprocess
import sys

import pytest
from tests.service_harness import DESIGN_RUN_S


def run(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", "modsynth.worker.cli", *args], capture_output=True, text=True,
                          timeout=DESIGN_RUN_S, cwd=cwd)


def test_design_paper_case_exit_0(paper_cli):
    # the session's one real `modsynth design examples/paper_case.json --out OUT` (tests/conftest.py)
    assert paper_cli.returncode == 0, paper_cli.stderr
    r = json.loads((paper_cli.out / "result.json").read_text())
    assert r["status"] == "succeeded" and r["dof"] <= 3
    assert "[search" in paper_cli.stderr and "%]" in paper_cli.stderr  # progress
    # its 2 worker processes end quietly (they once printed the CLI's SIGTERM handler's traceback)
    assert "Traceback" not in paper_cli.stderr and "Terminated" not in paper_cli.stderr, paper_cli.stderr[-2000:]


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


# ---- issue 25, item 6: complete help, the degrees warning (SIGTERM: tests/test_newcomer.py) ------------------------


def test_top_level_help_lists_every_command():
    from modsynth.worker.cli import build_parser

    p = run("--help")
    assert p.returncode == 0
    block = p.stdout.split("Commands:")[1].split("\n\n")[0]
    listed = set(re.findall(r"^  (\S+)", block, flags=re.M))  # continuation lines are indented further
    sub = next(a for a in build_parser()._actions if a.dest == "command")
    assert listed == set(sub.choices), listed ^ set(sub.choices)
    assert {"plan", "remap"} <= listed


def test_design_help_lists_every_output(paper_cli):
    """Every file the paper case's `design --out` wrote (the session's one run) is named in
    `design --help`."""
    p = run("design", "--help")
    assert p.returncode == 0
    written = [str(f.relative_to(paper_cli.out)) for f in paper_cli.out.rglob("*") if f.is_file()]
    text = " ".join(p.stdout.split())
    for name in written:
        if name.startswith("plots/"):
            assert name[len("plots/"):-len(".png")] in text.split("plots/{")[1].split("}")[0].split(","), name
        else:
            assert name in text, name
    assert "--prefix" in text and "--moveit" in text


def test_angles_that_look_like_degrees_warn_and_run(tmp_path):
    from modsynth.engine.spec import TaskSpec
    from modsynth.engine.spec_warnings import degrees_warning

    spec = tmp_path / "deg.json"
    spec.write_text(json.dumps({"task_locations": [{"position": [10.0, 0, 0], "orientation_rpy": [0, 0, 10]}]}))
    p = run("design", str(spec), "--out", str(tmp_path / "out"))
    assert p.returncode == 1 and (tmp_path / "out" / "result.json").is_file()  # a warning, not an error
    assert "warning: every angle of the spec is a whole number and task_locations.0.orientation_rpy has 10" \
        in p.stderr
    tsl = {"position": [0.3, 0, 0.3]}
    for rpy, warns in (([0, 0, 3], False), ([0, 0, 1.5708], False), ([0, 0, 4], True), ([0, 0, 0], False)):
        s = TaskSpec.model_validate({"task_locations": [{**tsl, "orientation_rpy": rpy}]})
        assert (degrees_warning(s) is not None) == warns, rpy
    mixed = TaskSpec.model_validate({"task_locations": [{**tsl, "orientation_rpy": [0, 0, 5]}],
                                     "obstacles": [{"type": "box", "size": [0.1] * 3, "position": [1, 1, 0],
                                                    "rpy": [0, 0, 0.3]}]})
    assert degrees_warning(mixed) is None  # one angle in radians: not every angle looks like degrees


def test_the_paper_case_lists_every_design_checked_side_by_side(paper_cli):
    """Issue 25, item 3: result.json's candidates are the designs of buildable_search, in the
    order checked, with units, mass, least clearance, cycle time, the checks and the failing one;
    candidates.png draws them; the log names a rejected design's failed check."""
    r = json.loads((paper_cli.out / "result.json").read_text())
    rows = r["candidates"]
    traced = [d for step in r["buildable_search"] for d in step["designs"]]
    assert len(rows) == len(traced) >= 2 and [c["index"] for c in rows] == list(range(1, len(rows) + 1))
    for c, d in zip(rows, traced):
        assert c["source"] == d["source"] and sum(c["checks"].values()) == d["checks_passed"]
        if c["failed"] is not None:
            assert d["failed"] == f"{c['failed']['check']}: {c['failed']['reason']}"
            assert not c["checks"][c["failed"]["check"]] and not c["accepted"]
            assert f"design {c['index']} rejected: {c['failed']['check']}: " in paper_cli.stderr
    [won] = [c for c in rows if c["accepted"]]
    assert won["dof"] == r["dof"] and won["units"] == r["modules"]["units"] and all(won["checks"].values())
    assert won["least_clearance_m"] == min(r["as_built"]["min_obstacle_clearance"], r["as_built"]["min_self_clearance"])
    assert won["cycle_time_s"] == pytest.approx(sum(s["duration_s"] for s in r["planning"]["segments"]))
    combo = next(x for x in r["modules"]["combinations"] if x["variants"] == r["modules"]["selected"])
    assert won["mass_kg"] == combo["mass_kg"]
    assert "INFEASIBLE" not in paper_cli.stderr
    assert (paper_cli.out / "plots" / "candidates.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_main_called_in_process_counts_the_time_limit_from_its_call(tmp_path, monkeypatch):
    """main() called again in a long-lived process (a test run, a script) gives the design its
    whole time_limit_s: it once counted from the module's import, so a design 600 s into a test
    session was cut before its first DoF ("not tried within the time limit")."""
    import time

    from modsynth.worker import cli

    monkeypatch.setattr(cli, "STARTED", time.monotonic() - 10_000.0)  # imported long ago
    spec = tmp_path / "s.json"
    spec.write_text(json.dumps({"task_locations": [{"position": [0.3, 0.0, 0.3]}, {"position": [0.0, 0.3, 0.3]}],
                                "time_limit_s": 60.0}))
    assert cli.main(["design", str(spec), "--out", str(tmp_path / "out"), "--quiet"]) == 0
    assert json.loads((tmp_path / "out" / "result.json").read_text())["untried_dof"] == []
