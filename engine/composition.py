"""The modules and urdf stages: synthesis result -> as-built arm, H/L selection, files.

``compose_modules`` (stage "modules") snaps the synthesized DH table to the catalog and
re-checks it (:mod:`engine.modules.as_built`), maps it to units (:mod:`engine.modules.mapping`)
and ranks the H/L sequences by static gravity torque at the as-built TSL joint values
(:mod:`engine.modules.combinations`).  ``export_artifacts`` (stage "urdf") writes
``robot.urdf``, ``robot.srdf``, ``bom.json`` and ``bom.csv``.  They describe the selected sequence; when
no sequence is within the nominal torques there is no selection (``modules.selected``
is null and ``modules.reason`` says so) and the files describe the sequence with the
least peak torque ratio, named in ``modules.exported`` so that the arm can still be
inspected and planned.
"""
from __future__ import annotations

import json
import re
from dataclasses import dataclass, replace
from typing import Callable, Optional

import fcl
import numpy as np

from modsynth.engine.spec import TaskSpec
from modsynth.engine.modules.as_built import AsBuilt, build_as_built
from modsynth.engine.export.bom import bom_documents
from modsynth.engine.modules.catalog import Catalog
from modsynth.engine.modules.combinations import Combination, path_energy, rank
from modsynth.engine.synthesis.kinematics import dh_from_rows
from modsynth.engine.synthesis.collision import fcl_signed, shape_geometry
from modsynth.engine.timings import stage
from modsynth.engine.task import Task
from modsynth.engine.modules.mass_model import body_poses, build_bodies, drawn_parts
from modsynth.engine.export.srdf import collision_pairs, srdf_xml
from modsynth.engine.export.urdf import urdf_xml

Progress = Callable[[float, str], None]
#: how ``modules.combinations`` is ordered and the selection made, per ``spec.selection``
RANKING = {"mass": "feasible (every |static gravity torque| <= nominal torque at every TSL) first, "
                   "by least total mass, then least peak torque ratio; infeasible by peak ratio",
           "energy": "selected: the feasible sequence (every |static gravity torque| <= nominal torque "
                     "at every TSL) with the least energy_j along the planned path, then least mass; "
                     "listed in the mass order (feasible by least mass, infeasible by peak ratio)"}


@dataclass
class Composition:
    """Outcome of the modules stage."""

    catalog: Catalog
    as_built: AsBuilt
    combinations: list[Combination]
    selected: Optional[str]
    reason: str
    collision_clearance: Optional[float] = None
    criterion: str = "mass"  # a key of RANKING

    @property
    def exported(self) -> str:
        """The sequence of the URDF and BOM: the selection, else the least peak ratio."""
        return self.selected or self.combinations[0].variants

    def result_fields(self) -> dict:
        """The ``as_built`` and ``modules`` fields of ``result.json``."""
        m = self.as_built.mapping
        return {"as_built": self.as_built.to_dict(), "modules": {
            "units": m.labels(self.exported), "exported": self.exported,
            "unit_types": m.k, "input_ports": m.ports,
            "combinations": [c.to_dict() for c in self.combinations],
            "selected": self.selected, "reason": self.reason, "ranking": RANKING[self.criterion],
            "min_collision_clearance": self.collision_clearance,
            "catalog": self.catalog.name, "catalog_assumed_values": self.catalog.assumptions()}}


def _noop(frac: float, msg: str) -> None:
    return None


def compose_modules(task: Task, synthesis: dict, progress: Optional[Progress] = None,
                    **as_built_effort) -> Composition:
    """As-built arm and H/L ranking for a succeeded ``synthesis`` result dict (timed as the
    stages ``as_built`` and ``composition``, :mod:`engine.timings`).

    as_built_effort : ``starts`` / ``grid_trials`` / ``last_resort`` / ``pull`` of
    :func:`engine.modules.as_built.build_as_built`."""
    with stage("composition"):
        return _compose(task, synthesis, progress, as_built_effort)


def _compose(task: Task, synthesis: dict, progress: Optional[Progress], as_built_effort: dict) -> Composition:
    spec = task.spec
    progress = progress or _noop
    if synthesis.get("status") != "succeeded" or not synthesis.get("dh"):
        raise ValueError("synthesis: composition needs a succeeded synthesis result with a dh table")
    cat = task.catalog
    dh = dh_from_rows(synthesis["dh"])
    progress(0.1, "snapping the DH table to the catalog and re-solving")
    with stage("as_built"):
        ab = build_as_built(task, dh, np.asarray(synthesis["joint_values"], dtype=float),
                            progress=lambda f, msg: progress(0.1 + 0.6 * f, msg), **as_built_effort)
    misses = (ab.evaluation.get("reach_violations") or []) + (ab.evaluation.get("clearance_violations") or [])
    progress(0.7, ("as-built design meets the task" if ab.feasible else
                   f"as-built design misses the task ({misses[0] if misses else 'see its evaluation'})")
             + "; ranking H/L sequences")
    combos = rank(ab.mapping, cat, ab.theta, task.base, spec.link_width, spec.payload_kg, task.wrenches)
    best = next((c for c in combos if c.feasible), None)
    if best is None:
        reason = (f"no H/L sequence keeps every joint within its nominal torque; the lowest peak "
                  f"torque ratio is {combos[0].peak_torque_ratio:.3f} ({combos[0].variants}), whose "
                  f"URDF and BOM are written for inspection only" + _worst_row(task, combos[0], cat))
    else:
        reason = (f"{best.variants}: lightest feasible ({best.mass_kg:.3f} kg, peak torque ratio "
                  f"{best.peak_torque_ratio:.3f}) of {len(combos)} sequences")
    progress(0.85, "clearance of the joint modules")
    comp = with_clearance(task, Composition(cat, ab, combos, best.variants if best else None,
                                            reason + _as_built_note(ab)))
    progress(1.0, comp.reason)
    return comp


def _worst_row(task: Task, c, cat) -> str:
    """Where sequence ``c`` needs the most of a nominal torque: the joint, the torque, the
    nominal and, at a process path's sample, the path and its wrench."""
    k, j = np.unravel_index(int(np.argmax(c.ratios)), c.ratios.shape)
    nominal = cat.actuators[c.variants[j]].nominal_torque_nm
    where = task.row_name(k)
    if task.layout is not None and task.layout.rows[k][0] == "path":
        where += f" under its wrench {task.layout.paths[task.layout.rows[k][1]].wrench_vector()} N, N m"
    return (f"; joint {j + 1} needs {abs(c.torques[k, j]):.3g} N m ({c.ratios[k, j]:.3f}x) at {where}, beyond its "
            f"nominal {nominal:.3g} N m")


def _as_built_note(ab: AsBuilt) -> str:
    return "" if ab.feasible else "; the as-built design does not meet the task: " + "; ".join(
        ab.evaluation["violations"])


def with_clearance(task: Task, comp: Composition) -> Composition:
    """``comp`` with the clearance of its exported modules, and a warning in its reason
    when they come closer to an obstacle than the safety margin."""
    spec = task.spec
    comp.collision_clearance = collision_clearance(task, comp)
    if comp.collision_clearance is not None and comp.collision_clearance < spec.safety_margin:
        comp.reason += (f"; warning: the URDF collision geometry (joint-module cylinders included) comes "
                        f"within {comp.collision_clearance:.4f} m of an obstacle (< safety margin "
                        f"{spec.safety_margin} m); the synthesis checks the link boxes only")
    return comp


def least_energy(combinations: list[dict]) -> Optional[dict]:
    """The torque-feasible entry of result.json's ``modules.combinations`` with the least
    ``energy_j`` [J], ties by least ``mass_kg``; None when no entry is feasible."""
    feasible = [c for c in combinations if c["feasible"]]
    return min(feasible, key=lambda c: (c["energy_j"], c["mass_kg"]), default=None)


def reselect(task: Task, comp: Composition, variants: str, why: str) -> Composition:
    """A copy of ``comp`` with ``variants`` selected (and exported), ``why`` as its reason
    and its module clearance re-checked."""
    return with_clearance(task, replace(comp, selected=variants, reason=why + _as_built_note(comp.as_built),
                                        criterion="energy"))


def collision_clearance(task: Task, comp: Composition) -> Optional[float]:
    """Least signed distance [m] from any URDF collision element (joint-module cylinders
    and link boxes of the exported composition) to any obstacle, over the TSL joint values.

    The synthesis guarantees clearance for the link boxes only; this says whether the
    joint modules fit too.  None without obstacles.
    """
    spec = task.spec
    if not spec.obstacles:
        return None
    m = comp.as_built.mapping
    bodies = build_bodies(m, comp.exported, comp.catalog, spec.link_width, spec.payload_kg)
    poses = body_poses(m.dh, comp.as_built.theta, task.base)
    obstacles = task.scene.fcl_objects
    best = np.inf
    for P in poses:
        for T_body, body in zip(P, bodies):
            for part in drawn_parts(body):
                T = T_body @ part.pose
                obj = fcl.CollisionObject(shape_geometry(part.shape), fcl.Transform(T[:3, :3], T[:3, 3]))
                best = min([best] + [fcl_signed(obj, o)[0] for o in obstacles])
    return float(best)


def robot_name(spec: TaskSpec) -> str:
    slug = re.sub(r"[^A-Za-z0-9_]+", "_", spec.name or "arm").strip("_") or "arm"
    return f"modsynth_{slug}"


def export_artifacts(task: Task, comp: Composition, progress: Optional[Progress] = None,
                     pairs: Optional[dict] = None) -> dict[str, str]:
    """``robot.urdf``, ``robot.srdf`` (MoveIt: group, TSL states, allowed collisions,
    :mod:`engine.export.srdf`), ``bom.json``, ``bom.csv`` of :attr:`Composition.exported`
    (timed as the stage ``export``).

    pairs : :func:`disabled_pairs` of ``comp`` when the caller has them already."""
    with stage("export"):
        return _export(task, comp, progress, pairs)


def _export(task: Task, comp: Composition, progress: Optional[Progress], pairs: Optional[dict]) -> dict[str, str]:
    spec = task.spec
    progress = progress or _noop
    m, v = comp.as_built.mapping, comp.exported
    urdf, bodies = arm_urdf(task, m, v, comp.catalog)
    progress(0.4, "URDF written; allowed-collision pairs for the SRDF")
    srdf = export_srdf(task, comp, comp.as_built.theta, pairs if pairs is not None else disabled_pairs(task, comp))
    progress(0.8, "SRDF written; building the bill of materials")
    bom_json, bom_csv = bom_documents(bodies, m, v, comp.catalog)
    progress(1.0, "robot.urdf, robot.srdf, bom.json, bom.csv")
    return {"robot.urdf": urdf, "robot.srdf": srdf, "bom.json": bom_json, "bom.csv": bom_csv}


def arm_urdf(task: Task, m, variants: str, cat) -> tuple[str, list]:
    """(``robot.urdf`` text, its bodies) of the mapped arm ``m`` (:class:`engine.modules.mapping.Mapping`)
    built with the H/L sequence ``variants`` from the catalog ``cat``."""
    spec = task.spec
    bodies = build_bodies(m, variants, cat, spec.link_width, spec.payload_kg)
    return urdf_xml(robot_name(spec), m.dh, variants, bodies, cat, task.base, tuple(spec.bounds.theta)), bodies


def disabled_pairs(task: Task, comp: Composition) -> dict[tuple[str, str], str]:
    """The link pairs the SRDF of :attr:`Composition.exported` excludes from self-collision
    checks, with their reasons (:func:`engine.export.srdf.collision_pairs`, seeded by
    ``spec.seed``, over the ``bounds.theta`` range)."""
    spec = task.spec
    m = comp.as_built.mapping
    bodies = build_bodies(m, comp.exported, comp.catalog, spec.link_width, spec.payload_kg)
    lo, hi = np.full(m.n, spec.bounds.theta[0]), np.full(m.n, spec.bounds.theta[1])
    return collision_pairs(bodies, m.dh, task.base, lo, hi, seed=spec.seed)


def export_srdf(task: Task, comp: Composition, tsl_joint_values, pairs: dict) -> str:
    """``robot.srdf`` of :attr:`Composition.exported` (:mod:`engine.export.srdf`) with
    group states at ``tsl_joint_values`` (N, n) [rad] and the :func:`disabled_pairs`."""
    spec = task.spec
    n = comp.as_built.mapping.n
    names = None if task.layout is None else [f"tsl_{r[1]}" if r[0] == "tsl" else f"path_{r[1]}_pose_{r[2]}"
                                              for r in task.layout.rows]
    return srdf_xml(robot_name(spec), [f"joint_{i + 1}" for i in range(n)], np.asarray(tsl_joint_values), pairs,
                    payload=spec.payload_kg > 0, state_names=names)


def compose(task: Task, synthesis: dict, progress_modules: Optional[Progress] = None,
            progress_urdf: Optional[Progress] = None) -> tuple[dict, dict[str, str]]:
    """Both stages: (``as_built`` + ``modules`` result fields, artifacts)."""
    comp = compose_modules(task, synthesis, progress_modules)
    return comp.result_fields(), export_artifacts(task, comp, progress_urdf)


def add_path_energies(task: Task, comp: Composition, modules: dict, paths_json: str) -> None:
    """Add ``energy_j`` (:func:`engine.modules.combinations.path_energy` along the planned
    segments) to every combination of the ``modules`` block of result.json."""
    spec = task.spec
    segs = [np.array([p["q"] for p in s["points"]]) for s in json.loads(paths_json)["segments"]
            if s.get("points")]
    for c in modules["combinations"]:
        c["energy_j"] = path_energy(comp.as_built.mapping, c["variants"], comp.catalog, task.base,
                                    spec.link_width, spec.payload_kg, segs)
    modules["energy"] = ("energy_j: work against gravity along the planned path, quasi-static "
                         "(sum of |tau dq|, no regeneration), per sequence; it makes the selection when "
                         "the spec's selection is 'energy'")
