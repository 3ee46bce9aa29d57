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
the wheel must carry the catalog (``modsynth/engine/data/catalog.json``) and no top-level
package but ``modsynth``; installed into the fresh venv, ``import modsynth;
modsynth.design("examples/paper_case.json")`` designs the paper case there, and
``import engine`` (or ``service``, ``worker``) fails.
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


@pytest.mark.timeout(900)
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
    names = zipfile.ZipFile(wheel).namelist()
    assert "modsynth/engine/data/catalog.json" in names
    # one top-level package: installed beside other packages named engine/service/worker, no clash
    assert {n.split("/")[0] for n in names} == {"modsynth", wheel.name.split("-")[0] + "-" +
                                                 wheel.name.split("-")[1] + ".dist-info"}, sorted(names)[:20]
    _the_wheel_designs_and_has_no_other_top_level_package(venv, wheel, tmp_path)


def _the_wheel_designs_and_has_no_other_top_level_package(venv: Path, wheel: Path, tmp_path: Path) -> None:
    """Install the wheel (no dependencies) into the fresh venv, give that venv this
    interpreter's third-party packages (plain path entries: every site-packages folder on
    this interpreter's path, the ones their .pth files added too, such as pinocchio's
    cmeel prefix; those .pth files, this checkout's editable install among them, are not
    run there), and run the Python API there,
    outside the checkout: ``modsynth.design`` on the paper case; ``import engine`` fails."""
    py = str(venv / "bin" / "python")
    subprocess.run([py, "-m", "pip", "install", "-q", "--no-deps", "--no-index", str(wheel)], check=True, timeout=300)
    purelib = subprocess.run([py, "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
                             capture_output=True, text=True, check=True).stdout.strip()
    deps = [p for p in sys.path if "site-packages" in p and Path(p).is_dir()]
    (Path(purelib) / "zz_project_deps.pth").write_text("\n".join(deps) + "\n")
    away = tmp_path / "elsewhere"
    away.mkdir()
    code = ("import json, modsynth\n"
            f"d = modsynth.design({str(ROOT / 'examples' / 'paper_case.json')!r})\n"
            "print(json.dumps({'file': modsynth.__file__, 'status': d.status, 'dof': d.dof, 'units': d.units, "
            "'urdf': (d.urdf or '')[:40]}))\n")
    env = {"PATH": "/usr/bin:/bin", "HOME": str(tmp_path)}
    out = subprocess.run([py, "-c", code], cwd=away, capture_output=True, text=True, timeout=600, env=env)
    assert out.returncode == 0, out.stderr[-3000:]
    doc = json.loads(out.stdout.strip().splitlines()[-1])
    assert doc["file"].startswith(purelib), doc  # the wheel's package, not this checkout
    assert doc["status"] == "succeeded" and doc["dof"] == 2 and doc["urdf"].startswith("<?xml"), doc
    for other in ("engine", "service", "worker"):
        gone = subprocess.run([py, "-c", f"import {other}"], cwd=away, capture_output=True, text=True, env=env)
        assert gone.returncode != 0 and "ModuleNotFoundError" in gone.stderr, (other, gone.stderr)
