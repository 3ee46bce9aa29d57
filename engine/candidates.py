"""Every design the whole-job search checked, side by side: ``result.json``'s ``candidates``.

The DoF search (:mod:`engine.design_search`) checks designs one after another, from the
catalog's twist tuples, the grid pull and the continuous multi-start, until one does the
job.  :func:`table` lists each of them in the order checked: its DoF, where it came from,
the H/L units and mass of the sequence it was exported with, its least clearance (the
as-built link boxes at its TSL joint values), its cycle time (the timed segments' total,
where every segment was planned), the four checks and the first that failed, whether
it is the design reported, and its ``arm`` as checked (the as-built DH table, the exported
H/L sequence and the TSL joint values of its checks), from which the viewer
(:mod:`engine.export.viewer`) draws each candidate's own URDF.
"""
from __future__ import annotations

from typing import Optional

from modsynth.engine.export.review import tsl_joint_values

CHECKS = ("reach", "clearance", "torque", "motion")


def _mass(modules: dict) -> Optional[float]:
    exported = modules.get("exported") or modules.get("selected")
    return next((c.get("mass_kg") for c in modules.get("combinations", []) if c.get("variants") == exported), None)


def _least_clearance(result: dict) -> Optional[float]:
    built = result.get("as_built") or {}
    values = [built.get(k) for k in ("min_obstacle_clearance", "min_self_clearance")]
    values = [v for v in values if v is not None]
    return min(values) if values else None


def _cycle_time(planning: Optional[dict]) -> Optional[float]:
    segments = (planning or {}).get("segments") or []
    if not segments or not all(s.get("ok") for s in segments):
        return None
    return float(sum(s.get("duration_s") or 0.0 for s in segments))


def arm_of(result: dict) -> Optional[dict]:
    """The arm as checked: ``dh`` (result.json's ``as_built.dh`` rows), ``variants`` (the
    exported H/L sequence) and ``joint_values`` (N, n) [rad] at the TSLs (the planned ones
    where planning re-solved them, else the as-built ones); None without an as-built table."""
    dh, variants = (result.get("as_built") or {}).get("dh"), (result.get("modules") or {}).get("exported")
    if not dh or not variants:
        return None
    return {"dh": dh, "variants": variants, "joint_values": tsl_joint_values(result)}


def entry(index: int, candidate, accepted: bool) -> dict:
    """One row: ``candidate`` a :class:`engine.design_search.Candidate`."""
    r = candidate.result
    modules = r.get("modules") or {}
    checks = r.get("checks") or {}
    failed = candidate.failed_check() if not accepted else None
    return {"index": index, "dof": candidate.dof, "source": candidate.source,
            "units": list(modules.get("units") or []), "mass_kg": _mass(modules),
            "least_clearance_m": _least_clearance(r), "cycle_time_s": _cycle_time(r.get("planning")),
            "checks": {k: bool(checks.get(k, {}).get("ok")) for k in CHECKS},
            "failed": None if failed is None else {"check": failed, "reason": checks[failed]["reason"]},
            "margins_ok": bool(candidate.margins_ok), "accepted": accepted, "arm": arm_of(r)}


def table(outcomes, accepted=None) -> list[dict]:
    """Every candidate of ``outcomes`` ({dof: DofOutcome}, in the order searched), numbered
    from 1 in the order checked; ``accepted`` the reported Candidate (None: none does the job)."""
    rows, k = [], 0
    for outcome in outcomes.values():
        for c in outcome.candidates:
            k += 1
            rows.append(entry(k, c, c is accepted))
    return rows


def rejected_line(index: int, candidate) -> str:
    """The log line of a design that does not do the job: ``design 3 rejected: clearance: ...``."""
    return f"design {index} rejected: {candidate.failed()}"
