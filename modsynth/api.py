"""The Python API: :func:`design` returns a :class:`Design` (docs/python.md).

Each call runs what the CLI command of the same job runs, in this process:
``design`` is ``modsynth design``, :meth:`Design.save` writes what ``--out`` writes,
:meth:`Design.plan` is ``modsynth plan``, :meth:`Design.remap` is ``modsynth remap`` and
:meth:`Design.moveit` is ``modsynth export --moveit``.  Bad input raises ``ValueError``
(pydantic's ``ValidationError`` for a spec), naming the field.
"""
from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping, Optional, Union

from modsynth.engine.spec import TaskSpec as Task

SpecLike = Union[str, Path, Mapping[str, Any], Task]


def _task(spec: SpecLike) -> Task:
    """The validated spec of a path (JSON, mesh files relative to it), a dict or a Task."""
    if isinstance(spec, Task):
        return spec
    if isinstance(spec, (str, Path)):
        from modsynth.engine.importers.mesh_files import file_reader, inline_mesh_files

        path = Path(spec)
        raw = inline_mesh_files(json.loads(path.read_text()), file_reader(path.absolute().parent))
        return Task.model_validate(raw)
    return Task.model_validate(dict(spec))


@dataclass
class Design:
    """A designed arm: ``result`` (``result.json``), ``artifacts`` (file name -> text:
    ``robot.urdf``, ``robot.srdf``, ``bom.json``, ``bom.csv``, ``paths.json``) and its ``task``
    (the validated spec).  result.json's fields read as attributes (``d.status``, ``d.dof``,
    ``d.checks``, ``d.as_built``, ...); ``units`` is the module sequence (e.g. ["L3", "L4"])."""

    task: Task
    result: dict
    artifacts: dict = field(default_factory=dict)

    def __getattr__(self, name: str) -> Any:
        if name in ("task", "result", "artifacts"):
            raise AttributeError(name)
        if name in self.result:
            return self.result[name]
        raise AttributeError(f"Design has no attribute or result field {name!r}")

    @property
    def ok(self) -> bool:
        return self.result.get("status") == "succeeded"

    @property
    def units(self) -> Optional[list]:
        return (self.result.get("modules") or {}).get("units")

    @property
    def urdf(self) -> Optional[str]:
        return self.artifacts.get("robot.urdf")

    @property
    def srdf(self) -> Optional[str]:
        return self.artifacts.get("robot.srdf")

    def files(self) -> dict:
        """Every file ``modsynth design --out`` writes: path -> text or bytes."""
        from modsynth.engine.export.viewer import design_files

        return design_files(self.task, self.result, self.artifacts)

    def save(self, out: Union[str, Path]) -> list[str]:
        """Write :meth:`files` under ``out`` (created); returns their paths."""
        from modsynth.engine.export.viewer import write_files

        out = Path(out)
        out.mkdir(parents=True, exist_ok=True)
        return write_files(out, self.files())

    def viewer(self) -> str:
        """The single-file viewer page (``viewer.html``, everything inlined)."""
        return self.files()["viewer.html"]

    def plan(self, targets: list, obstacles: Optional[list] = None) -> dict:
        """The as-built arm through new targets (a list shaped like ``task_locations``):
        the plan document (``plan.json``), with the timed paths under ``"paths"``."""
        from modsynth.engine.replan import replan
        from modsynth.service.job_requests import PlanRequest, plan_spec

        if not self.result.get("as_built"):
            raise ValueError("the design has no as-built arm to plan for")
        body: dict = {"task_locations": list(targets)}
        if obstacles is not None:
            body["obstacles"] = list(obstacles)
        spec = plan_spec(self.task.model_dump(mode="json"), PlanRequest.model_validate(body))
        doc, paths = replan(spec, self.result)
        return {**doc, "paths": json.loads(paths)}

    def remap(self, catalog: Mapping[str, Any]) -> "Design":
        """This design's DH table mapped to ``catalog`` (merged over the default one) and
        re-checked: a new :class:`Design` (its ``checks`` say which check fails)."""
        from modsynth.engine.remap import remap
        from modsynth.service.job_requests import MappingRequest, mapping_spec

        spec = mapping_spec(self.task.model_dump(mode="json"), self.result["dof"],
                            MappingRequest.model_validate({"catalog": dict(catalog)}))
        out = remap(spec, self.result)
        return Design(spec, out.result, dict(out.artifacts))

    def moveit(self, out: Union[str, Path]) -> Path:
        """Write a MoveIt 2 config package into ``out/<robot>_moveit_config/``; returns that folder."""
        from modsynth.worker.exports import write_package

        if not self.urdf:
            raise ValueError(f"the design has no URDF ({self.result.get('status')})")
        return write_package(Path(out).resolve(), self.task.model_dump(mode="json"), self.urdf, self.srdf)


def design(spec: SpecLike, **options: Any) -> Design:
    """Design the arm for ``spec`` (a spec file's path, a dict or a :class:`Task`).

    options : spec fields to override (``seed=1``, ``time_limit_s=60``, ...); an unknown
    name is refused like an unknown spec field."""
    from modsynth.engine.pipeline import run_design
    from modsynth.engine.task import prepare_task

    task = _task(spec)
    if options:
        task = Task.model_validate({**task.model_dump(mode="json"), **options})
    out = run_design(task, task=prepare_task(task))
    return Design(task, out.result, dict(out.artifacts))


def import_cobra(path: Union[str, Path], assets: Optional[Union[str, Path]] = None) -> Task:
    """A CoBRA task file converted to a validated :class:`Task` (its mesh files read
    beside the task file, or under ``assets``)."""
    from modsynth.engine.importers.cobra import convert_task
    from modsynth.worker.cobra_command import cobra_reader

    path = Path(path)
    raw = convert_task(json.loads(path.read_text()), cobra_reader(path, Path(assets) if assets else None))
    return Task.model_validate(raw)
