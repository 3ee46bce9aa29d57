"""``make run`` installs the runtime dependencies only, and the package builds without
packaging warnings.

What is checked, exactly: ``make -n -B run`` (the commands make would run from scratch)
installs the project with ``pip install -e .``, no extras; that pip command, with
``--dry-run --report``, is run by a fresh venv (``python3 -m venv``, the Makefile's
``PY``) against the package index, which resolves what ``make run`` would install on a
fresh machine without installing it (the resolution is real; the install is not done,
to keep the suite fast).  The test-only packages are the dependency closure of the
``test`` extra minus that of the runtime requirements, read from this interpreter's
installed metadata (``make test`` installed both); none may be in the report.  Then the
wheel is built (``pip wheel --no-deps``, with build isolation as pip does on a fresh
machine), its log must hold no setuptools warning about the packages configuration, and
the wheel must carry the catalog (``engine/data/catalog.json``).
"""
from __future__ import annotations

import json
import re
import shlex
import subprocess
import sys
import tomllib
import zipfile
from importlib import metadata
from pathlib import Path

import pytest

from tests.service_harness import ROOT


def _name(req: str) -> str:
    return re.split(r"[\s\[<>=!~;(]", req.strip(), maxsplit=1)[0].lower().replace("_", "-")


def closure(requirements: list[str]) -> set[str]:
    """Normalized names of ``requirements`` and of everything they require, as installed
    here (environment markers honoured, requested extras such as ``trimesh[easy]`` followed)."""
    from packaging.requirements import Requirement

    seen: set[tuple[str, str]] = set()
    todo = [(Requirement(r), "") for r in requirements]  # (requirement, the extra it came with)
    while todo:
        req, extra = todo.pop()
        name = req.name.lower().replace("_", "-")
        if req.marker is not None and not req.marker.evaluate({"extra": extra}):
            continue
        for wanted in ("", *sorted(req.extras)):
            if (name, wanted) in seen:
                continue
            seen.add((name, wanted))
            try:
                todo.extend((Requirement(r), wanted) for r in metadata.requires(req.name) or [])
            except metadata.PackageNotFoundError:
                pass
    return {name for name, _ in seen}


def _make_run_install() -> list[str]:
    """The pip install command of ``make run`` on a fresh machine, as argv."""
    plan = subprocess.run(["make", "-n", "-B", "run"], cwd=ROOT, capture_output=True, text=True, check=True)
    installs = [ln for ln in plan.stdout.splitlines() if "pip install" in ln and "--upgrade pip" not in ln]
    assert len(installs) == 1, plan.stdout
    assert "[test]" not in installs[0] and ".[" not in installs[0], installs[0]
    return shlex.split(installs[0])


@pytest.mark.timeout(420)
def test_make_run_installs_no_test_only_package(tmp_path: Path) -> None:
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    runtime = closure(project["dependencies"])
    test_only = closure(project["optional-dependencies"]["test"]) - runtime
    assert {"pytest", "schemathesis", "hypothesis"} <= test_only, test_only  # the extras are installed here

    argv = _make_run_install()
    venv = tmp_path / "venv"
    subprocess.run(["python3", "-m", "venv", str(venv)], check=True)
    py = str(venv / "bin" / "python")
    pip = [py if a.endswith("/python") else a for a in argv]  # .venv/bin/python -> the fresh venv's
    report = tmp_path / "report.json"
    resolve = subprocess.Popen([*pip, "--dry-run", "--report", str(report)], cwd=ROOT,
                               stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    build = subprocess.Popen([py, "-m", "pip", "wheel", "--no-deps", "-v", "-w", str(tmp_path / "wheel"), str(ROOT)],
                             stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    resolve_log, _ = resolve.communicate(timeout=400)
    build_log, _ = build.communicate(timeout=400)
    assert resolve.returncode == 0, resolve_log[-3000:]
    installed = {_name(i["metadata"]["name"]) for i in json.loads(report.read_text())["install"]}
    assert {"numpy", "scipy", "fastapi", "uvicorn", "ompl", "python-fcl", "sqlalchemy"} <= installed, installed
    assert not installed & test_only, f"make run would install test-only packages: {sorted(installed & test_only)}"

    assert build.returncode == 0, build_log[-3000:]
    for warning in ("absent from the", "Package would be ignored", "SetuptoolsDeprecationWarning"):
        assert warning not in build_log, build_log[max(0, build_log.find(warning) - 2000):][:4000]
    wheel = next((tmp_path / "wheel").glob("modsynth-*.whl"))
    assert "engine/data/catalog.json" in zipfile.ZipFile(wheel).namelist()
