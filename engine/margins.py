"""Margins beyond the limits (the spec's ``margins``): how much room a design leaves.

A design that does the job may sit on the edge: 5.05 mm of clearance against delta = 5 mm,
a 9.1 mm error against a 10 mm tolerance.  ``margins: {clearance_m, tolerance_fraction,
strict}`` asks for clearance >= delta + clearance_m and every TSL error <= tolerance_fraction
of its tolerance (the tolerance model's normalized error, :meth:`engine.tolerance.Tolerances.normalized`:
1 on the tolerance's edge), both at the TSL joint values the paths start and end at, on the
exact link-box clearances that ``result.json`` reports (``min_obstacle_clearance``,
``min_self_clearance``).

- preferred (the default): :func:`judge` marks each design that does the job; the DoF search
  (:mod:`engine.design_search`) goes on past one without the margins, within its design
  counts, and accepts the first with them, else the first that does the job;
- ``strict``: a design without them fails its clearance or reach check, with the reason.

:func:`report` is ``result.json``'s ``margins``: what was asked and what the design achieved.
"""
from __future__ import annotations

from typing import Optional

import numpy as np

from modsynth.engine.synthesis.kinematics import dh_from_rows, forward_kinematics
from modsynth.engine.synthesis.search import evaluate_design
from modsynth.engine.task import Task


def achieved(task: Task, result: dict) -> Optional[dict]:
    """{least_clearance_m, clearance_m (beyond delta), tolerance_fraction} of a design's
    ``result.json`` fields at its planned (else as-built) TSL joint values; None without an arm."""
    built = result.get("as_built") or {}
    q = (result.get("planning") or {}).get("joint_values") or built.get("joint_values")
    if not built.get("dh") or not q:
        return None
    dh, Q = dh_from_rows(built["dh"]), np.asarray(q, dtype=float)
    ev = evaluate_design(task, dh, Q)
    least = [c for c in (ev["min_obstacle_clearance"], ev["min_self_clearance"]) if c is not None]
    e_p, e_o = task.targets.tol.normalized(forward_kinematics(dh, Q, task.base)[:, -1])
    return {"least_clearance_m": min(least) if least else None,
            "clearance_m": min(least) - task.spec.safety_margin if least else None,
            "tolerance_fraction": float(np.maximum(e_p, e_o).max())}


def shortfalls(task: Task, got: Optional[dict]) -> tuple[list[str], list[str]]:
    """(clearance, tolerance) texts of the asked margins that ``got`` (:func:`achieved`) misses."""
    m = task.spec.margins
    if m is None:
        return [], []
    if got is None:
        return ["no arm to measure the margins of"], []
    clear, tol = [], []
    if got["clearance_m"] is not None and got["clearance_m"] < m.clearance_m:
        clear.append(f"margin: least clearance {got['least_clearance_m'] * 1e3:.2f} mm < delta + margin "
                     f"{(task.spec.safety_margin + m.clearance_m) * 1e3:.2f} mm")
    if got["tolerance_fraction"] > m.tolerance_fraction:
        tol.append(f"margin: largest TSL error {got['tolerance_fraction']:.3f} of its tolerance > "
                   f"{m.tolerance_fraction:g}")
    return clear, tol


def judge(task: Task, candidate) -> bool:
    """Whether ``candidate`` (a :class:`engine.design_search.Candidate` that does the job)
    has the margins; with ``strict``, a miss fails its clearance or reach check instead."""
    if task.spec.margins is None or not candidate.ok:
        return True
    clear, tol = shortfalls(task, achieved(task, candidate.result))
    if task.spec.margins.strict:
        checks = candidate.result["checks"]
        for key, why in (("clearance", clear), ("reach", tol)):
            if why:
                checks[key] = {"ok": False, "reason": "; ".join(why) + " (margins.strict)"}
    return not (clear or tol)


def report(task: Task, result: dict) -> dict:
    """``result.json``'s ``margins``: ``requested`` (the spec's, or null), the achieved
    ``clearance_m`` beyond delta, ``least_clearance_m``, ``tolerance_fraction``, and ``met``
    (null when nothing was requested)."""
    m = task.spec.margins
    got = achieved(task, result)
    out = {"requested": m.model_dump() if m is not None else None,
           **(got or {"least_clearance_m": None, "clearance_m": None, "tolerance_fraction": None})}
    clear, tol = shortfalls(task, got)
    out["met"] = None if m is None else not (clear or tol)
    if clear or tol:
        out["missed"] = clear + tol
    return out
