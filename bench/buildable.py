"""The whole-job search on tasks made from buildable, movable witness arms.

Families (tests/witness.py): 3 full poses from a 3-DoF arm, 4 and 5 full poses from a
4-DoF arm, 4 positions from a 2-DoF arm, and a cluttered 3-DoF variant (12 boxes).  For
each task: the witness DoF, the reported DoF, the status and the four checks (R reach,
C clearance, T torque, M motion; upper case = ok), the planned segments, the seconds,
and an independent re-check of every "succeeded" design from its files
(tests/job_reference.py: pinocchio FK/gravity, python-fcl on the URDF geometry, dense
path re-check).  The baseline column is what the witness itself is: its DoF.

Usage: python bench/buildable.py [--seeds 10] [--families 3dof_3poses,...]
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))

from tests.job_reference import recheck_job  # noqa: E402
from tests.witness import FAMILIES, witness_task  # noqa: E402
from modsynth.engine.pipeline import run_design  # noqa: E402


def run_one(family: str, seed: int) -> dict:
    n, N, position_only, boxes = FAMILIES[family]
    spec, dh, q = witness_task(n, N, seed, position_only, boxes)
    t0 = time.perf_counter()
    out = run_design(spec)
    secs = time.perf_counter() - t0
    r = out.result
    checks = "".join(k[0].upper() if c["ok"] else k[0] for k, c in r["checks"].items())
    segs = r.get("planning", {}).get("segments", [])
    recheck = "-"
    if r["status"] == "succeeded":
        try:
            recheck_job(spec.model_dump(mode="json"), r, out.artifacts, Path(tempfile.mkdtemp()))
            recheck = "ok"
        except AssertionError as e:
            recheck = f"FAILED {str(e)[:60]}"
    won = [d["source"] for b in r.get("buildable_search", []) if b["feasible"] for d in b["designs"]
           if d["failed"] is None]
    return {"family": family, "seed": seed, "witness": n, "dof": r["dof"], "status": r["status"],
            "source": won[0] if won else "-",
            "designs": sum(b["designs_checked"] for b in r.get("buildable_search", [])),
            "checks": checks, "planned": f"{sum(s['ok'] for s in segs)}/{max(len(segs), N - 1)}",
            "seconds": secs, "recheck": recheck, "reason": r["reason"]}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--first-seed", type=int, default=0)
    ap.add_argument("--families", default=",".join(FAMILIES))
    ap.add_argument("--json", help="also write the rows to this file")
    args = ap.parse_args()
    rows = []
    print(f"{'family':24s} {'seed':>4s} {'witness':>7s} {'dof':>4s} {'status':>10s} {'checks':>6s} "
          f"{'planned':>7s} {'s':>6s} {'designs':>7s} {'source':>13s}  recheck", flush=True)
    for family in args.families.split(","):
        for seed in range(args.first_seed, args.first_seed + args.seeds):
            row = run_one(family, seed)
            rows.append(row)
            print(f"{family:24s} {seed:4d} {row['witness']:7d} {str(row['dof']):>4s} {row['status']:>10s} "
                  f"{row['checks']:>6s} {row['planned']:>7s} {row['seconds']:6.1f} {row['designs']:7d} {row['source']:>13s}  "
                  f"{row['recheck']}", flush=True)
            if row["status"] != "succeeded":
                print(f"    reason: {row['reason'][:300]}", flush=True)
    print("\nfamily                   dof<=witness  succeeded  rechecked  max s  mean s")
    for family in args.families.split(","):
        fr = [r for r in rows if r["family"] == family]
        ok = sum(r["dof"] is not None and r["dof"] <= r["witness"] and r["status"] == "succeeded" for r in fr)
        print(f"{family:24s} {ok:6d}/{len(fr):<5d} {sum(r['status'] == 'succeeded' for r in fr):6d} "
              f"{sum(r['recheck'] == 'ok' for r in fr):10d} {max(r['seconds'] for r in fr):7.1f} "
              f"{sum(r['seconds'] for r in fr) / len(fr):7.1f}")
    if args.json:
        Path(args.json).write_text(json.dumps(rows, indent=1))


if __name__ == "__main__":
    main()
