"""The truth of a job's ``eta_s`` on the whole-job bench (issue 21, item 5).

``modsynth design`` prints a progress line per report on stderr ("[search     42.0%] dof 3:
..."); :func:`read_progress` keeps each with the seconds since the process started.
:func:`eta_at` takes the first report at or past ``AT`` (20 %) of the job's overall
progress (:func:`modsynth.worker.kinds.overall`, what a polling client sees), the ETA the
worker would give there (:func:`modsynth.worker.runner.eta`, the mean rate so far) and the
time that was actually left; the issue asks for their ratio within a factor of 2.  As in
the service, where a job's engine runs in a process forked from a worker that has its
imports, the job runs from the engine's first report to its last (the CLI's imports
before and its views after are not the job's).  A job whose first report past 20 % is
its last has no ETA to judge ("-").
"""
from __future__ import annotations

import re
from typing import Optional

from modsynth.worker.kinds import STAGES, overall
from modsynth.worker.runner import eta

AT = 0.2  # of the overall progress
FACTOR = 2.0
LINE = re.compile(r"^\[(\w+)\s+([\d.]+)%\] (.*)$")


def read_progress(lines: list[tuple[float, str]]) -> tuple[list[list], list[str]]:
    """(progress [[t [s], stage, fraction, message]], the other stderr lines) of
    timestamped stderr lines."""
    reports, other = [], []
    for t, line in lines:
        m = LINE.match(line)
        if m:
            reports.append([round(t, 3), m.group(1), float(m.group(2)) / 100.0, m.group(3)])
        else:
            other.append(line)
    return reports, other


def eta_at(progress: list[list], at: float = AT) -> Optional[dict]:
    """At the first report past ``at`` of the overall progress: the ETA [s] given, the
    seconds actually left and their ratio (None when no report got that far)."""
    job = [(t, stage, frac) for t, stage, frac, _ in progress if stage in STAGES["design"]]
    if not job:
        return None
    start, end = job[0][0], job[-1][0]
    for t, stage, frac in job:
        p = overall("design", stage, frac)
        if p >= at:
            est, left = eta(t - start, p), end - t
            return {"progress": round(p, 3), "t": round(t - start, 2), "eta_s": est, "left_s": round(left, 2),
                    "ratio": round(est / left, 2) if est is not None and left > 0 else None}
    return None


def within(e: Optional[dict]) -> bool:
    return e is not None and e["ratio"] is not None and 1.0 / FACTOR <= e["ratio"] <= FACTOR


def table(rows: list[dict]) -> list[str]:
    """The ETA figures of the rows that reported progress, and the count within the factor."""
    got = [r for r in rows if r.get("eta") and r["kind"] != "refuse"]
    if not got:
        return []
    out = [f"\neta_s at {AT:.0%} of the job (the worker's ETA then, against the seconds actually left):",
           f"{'task':22s} {'seed':>4s} {'at s':>6s} {'eta s':>6s} {'left s':>6s} {'ratio':>6s}"]
    for r in got:
        e = r["eta"]
        out.append(f"{r['task']:22s} {str(r['seed'] if r['seed'] is not None else '-'):>4s} {e['t']:6.1f} "
                   f"{e['eta_s']:6.1f} {e['left_s']:6.1f} {e['ratio'] if e['ratio'] is not None else '-':>6}"
                   f"  {'ok' if within(e) else 'OUT'}")
    judged = [r for r in got if r["eta"]["ratio"] is not None]
    out.append(f"within a factor of {FACTOR:g}: {sum(within(r['eta']) for r in judged)}/{len(judged)}"
               f" ({len(got) - len(judged)} ended at their first report past {AT:.0%})")
    return out
