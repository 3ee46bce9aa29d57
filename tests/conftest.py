"""Suite-wide fixtures and the pytest-xdist grouping (``make test`` runs ``-n 2``).

Shared runs: several files check the same real CLI run from different sides; each such
run is made once per session here instead of once per file.  Every consumer only reads
the run's directory; one that writes into it (``plan``/``remap``/``export``) copies it first.

Grouping: each file is one xdist group (module-scoped fixtures stay computed once), and the
files that share a session run form one group, so the run is made once, not once per worker;
a test of another file that uses a shared run joins that run's group.
The slowest files are collected first, so the two workers finish at about the same time.
"""
from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path
from types import SimpleNamespace

import pytest
from tests.service_harness import DESIGN_RUN_S

ROOT = Path(__file__).resolve().parent.parent

if os.environ.get("PYTEST_XDIST_WORKER"):
    # under -n 2 the other xdist worker's CPU-bound tests (not niced) would starve the queue
    # workers (niced +10 by default) of this one's servers for minutes; the same processes, but
    # the test servers' workers compete at equal priority (no test checks the niceness)
    os.environ.setdefault("MODSYNTH_WORKER_NICE", "0")

#: files that use one session run: one xdist group each
SHARED_GROUPS = {
    "paper_cli": ("test_cli.py", "test_composition_cli.py", "test_revise_cli.py", "test_viewer.py",
                  "test_determinism.py"),
    "moveit_cli": ("test_moveit_export.py", "test_moveit_scene.py", "test_trajectory_export.py"),
}
#: the slowest files first (measured with --durations), longest groups first
FIRST = ("test_viewer.py", "test_readme.py", "test_e2e_service.py", "test_e2e_revisions.py",
         "test_queue_processes.py", "test_moveit_service.py", "test_cobra.py", "test_golden.py")


def _group(path: Path, fixtures: tuple[str, ...] = ()) -> str:
    """A file's group: its shared run's (whole files: they may have module fixtures), else
    the shared run a test of another file uses, else the file's own."""
    for group, files in SHARED_GROUPS.items():
        if path.name in files:
            return group
    return next((g for g in SHARED_GROUPS if g in fixtures), path.name)


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    """One xdist group per file (or per shared run), slow groups first (a stable sort:
    the order within a file is kept)."""
    order = {}
    for name in FIRST:
        order.setdefault(_group(Path(name)), len(order))
    groups = {item: _group(item.path, tuple(getattr(item, "fixturenames", ()))) for item in items}
    for item in items:
        item.add_marker(pytest.mark.xdist_group(groups[item]))
    items.sort(key=lambda it: order.get(groups[it], len(order)))


@pytest.fixture(scope="session")
def paper_cli(tmp_path_factory: pytest.TempPathFactory) -> SimpleNamespace:
    """``modsynth design examples/paper_case.json --out OUT`` in a real process, progress
    on stderr (not ``--quiet``), its designs checked on 2 worker processes (test_determinism
    compares it with an inline run): ``out`` (read only), ``returncode``, ``stderr``."""
    out = tmp_path_factory.mktemp("paper-cli") / "out"
    res = subprocess.run([sys.executable, "-m", "modsynth.worker.cli", "design", str(ROOT / "examples" / "paper_case.json"),
                          "--out", str(out)], cwd=ROOT,
                         env=dict(os.environ, PYTHONPATH=str(ROOT), MODSYNTH_PROCESSES="2"),  # 2 worker processes
                         capture_output=True, text=True, timeout=DESIGN_RUN_S)
    return SimpleNamespace(out=out, returncode=res.returncode, stderr=res.stderr)


@pytest.fixture(scope="session")
def moveit_cli(tmp_path_factory: pytest.TempPathFactory) -> SimpleNamespace:
    """``modsynth design SPEC --out OUT --moveit DIR --prefix --quiet`` of tests/test_moveit_export.py's
    SPEC in a real process: ``out`` and ``pkg`` (``DIR/<robot>_moveit_config``; read only),
    ``returncode``, ``stderr``.  Its names carry the prefix ``moveit_export_`` (from the name)."""
    from tests.test_moveit_export import ROBOT, run_design

    tmp = tmp_path_factory.mktemp("moveit-cli")
    res = run_design(tmp / "out", tmp / "pkg")
    return SimpleNamespace(out=tmp / "out", pkg=tmp / "pkg" / f"{ROBOT}_moveit_config", returncode=res.returncode,
                           stderr=res.stderr)
