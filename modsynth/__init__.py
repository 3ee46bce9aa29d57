"""modsynth: design the modular robot arm with the fewest joints that does a job.

The Python API (docs/python.md)::

    import modsynth
    d = modsynth.design("examples/paper_case.json")   # or a dict, or a modsynth.Task
    d.status, d.dof, d.units, d.checks                 # result.json's fields, as attributes
    d.urdf                                             # the as-built arm's URDF (text)
    d.save("out/")                                     # what `modsynth design --out out/` writes
    d.plan([{"position": [0.3, 0.0, 0.4]}])            # the arm through new targets
    d.remap({"actuators": {...}})                      # the design on another catalog
    d.moveit("pkg/")                                   # a MoveIt 2 config package

The installed packages live under this one name: ``modsynth.engine`` (the pure design
stages), ``modsynth.service`` (the HTTP API) and ``modsynth.worker`` (queue workers and
the CLI).  In the repository they are the top-level folders ``engine/``, ``service/``
and ``worker/`` (pyproject.toml maps them with ``package-dir``); a checkout used without
installing finds them through this package's path, below.
"""
from __future__ import annotations

from pathlib import Path as _Path

# a source checkout (this folder beside engine/, service/, worker/): the subpackages are
# the sibling folders; an installed wheel has them inside this folder
_here = _Path(__file__).resolve().parent
if not (_here / "engine").is_dir() and (_here.parent / "engine" / "__init__.py").is_file():
    __path__.append(str(_here.parent))  # type: ignore[name-defined]  # noqa: F821

from modsynth.api import Design, Task, design, import_cobra  # noqa: E402

__all__ = ["Design", "Task", "design", "import_cobra", "__version__"]


def __getattr__(name: str):
    if name == "__version__":  # lazily: importing the engine alone loads nothing of the service
        from modsynth.service import __version__

        return __version__
    raise AttributeError(f"module 'modsynth' has no attribute {name!r}")
