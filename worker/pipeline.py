"""The design pipeline: spec -> synthesis -> modules -> urdf/bom -> planning.

Pure orchestration of the stage modules; no FastAPI, no SQLAlchemy.  The CLI and the
queue worker both call :func:`run_design`.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable, Optional

from service.spec import TaskSpec

# progress(stage, fraction in [0, 1] of that stage, message)
ProgressFn = Callable[[str, float, str], None]
CancelFn = Callable[[], bool]

STAGES = ("synthesis", "modules", "urdf", "planning")


class Cancelled(Exception):
    """Raised between (or inside) stages when the caller asked to stop."""


@dataclass
class DesignOutput:
    """What a design run produces.

    result : the ``result.json`` document (status "succeeded" | "infeasible").
    artifacts : file name -> text content (``robot.urdf``, ``bom.json``, ``bom.csv``,
        ``paths.json``), only for the stages that ran.
    """

    result: dict
    artifacts: dict[str, str] = field(default_factory=dict)


def run_design(spec: TaskSpec, progress: Optional[ProgressFn] = None,
               should_cancel: Optional[CancelFn] = None) -> DesignOutput:
    """Run every stage on ``spec``; later stages run only on a feasible design."""
    from worker import composition, motion, synthesis

    def report(stage: str) -> Callable[[float, str], None]:
        def f(frac: float, msg: str) -> None:
            if should_cancel is not None and should_cancel():
                raise Cancelled(f"cancelled during {stage}")
            if progress is not None:
                progress(stage, frac, msg)
        return f

    syn = synthesis.synthesize(spec, progress=report("synthesis"))
    result = syn.to_dict()
    out = DesignOutput(result=result)
    if result["status"] != "succeeded":
        return out
    comp = composition.compose_modules(spec, result, progress=report("modules"))
    result.update(comp.result_fields())
    out.artifacts.update(composition.export_artifacts(spec, comp, progress=report("urdf")))
    built = result["as_built"]  # plan the as-built arm (links + module cylinders), timed by its units
    result["planning"], out.artifacts["paths.json"] = motion.run_stage(
        spec, motion.dh_array(built["dh"]), built["joint_values"], units=comp.selected,
        attachments=motion.module_attachments(comp.as_built.mapping, comp.selected, comp.catalog, spec.link_width),
        progress=report("planning"))
    composition.add_path_energies(spec, comp, result["modules"], out.artifacts["paths.json"])
    return out
