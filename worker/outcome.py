"""One line on a design's outcome, shared by the CLI summary and the job's final message."""
from __future__ import annotations


def summary(result: dict) -> str:
    """``succeeded: dof 2, units L3-L4`` or ``infeasible: <reason>`` for a result.json dict."""
    status = result.get("status")
    if status != "succeeded":
        return f"{status}: {result.get('reason') or 'no reason given'}"
    units = (result.get("modules") or {}).get("units")
    line = f"succeeded: dof {result.get('dof')}" + (f", units {'-'.join(units)}" if units else "")
    planning = result.get("planning")
    if planning is not None and not planning.get("ok"):
        line += "; some motions could not be planned (see planning.segments)"
    return line
