"""Process paths (issue 22): CoBRA's traj_1 and path tasks made from buildable witness arms.

Tasks: ``traj_1`` (CoBRA's simple/traj_1: 1000 poses along x from (0, 0.5, 0.5) to
(-0.5, 0.5, 0.5), identity orientation, 1 mm and 1 mrad, the base at the origin; read with
engine.importers.cobra when it imports follow goals, else built by hand from the same
numbers) and the path witness families of tests/path_witness.py (one path of 300 poses
along a straight joint-space line of a buildable n-joint witness, 2 boxes beside it).

Per task: the witness DoF (traj_1: 3, a planar arm does it), the reported DoF, the status,
the checks (R reach, C clearance, T torque, M motion, P path; upper case = ok), the seconds,
and an independent re-check of every follow segment of paths.json, apart from the engine
(pinocchio on robot.urdf, its ``tool`` frame; tests/job_reference.py's Arm):

  dev@pose   the worst normalized tolerance error (max of position / tolerance and geodesic
             angle / tolerance; <= 1 is within) of the state whose ``pose`` is each pose index;
  dev@state  the same at every state, against the pose interpolated at its fractional
             ``pose`` (position linear, rotation slerp), the path the follow claims to keep;
  miss       poses with no state at them, plus poses tests/job_reference.tsl_misses rejects;
  step       the largest joint change between consecutive states [deg];
  stalls     consecutive states with the very same joint values (the follow did not move);
  clear      the least distance of the URDF's collision geometry to the obstacles over the
             follow states [mm] (Arm.clearance; "*" when an SRDF-enabled pair touches);
  tau        the largest |RNEA(q, qd, qdd) - J^T w| / nominal torque over the follow states
             (pinocchio on robot.urdf, the catalog's nominal torques of the selected modules);
  dur s      the follow's duration in paths.json [s]; len m  the path's length (its poses' polyline) [m].

Usage: python bench/paths.py [--seeds 3] [--families traj_1,path_3dof_oriented,...] [--json out.json]
"""
from __future__ import annotations

import argparse
import json
import math
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation, Slerp

sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))

import pinocchio as pin  # noqa: E402

from modsynth.engine.pipeline import run_design  # noqa: E402
from modsynth.engine.spec import TaskSpec  # noqa: E402
from tests.job_reference import CATALOG, Arm, tsl_misses  # noqa: E402
from tests.modules_helpers import pin_q  # noqa: E402
from tests.path_witness import PATH_FAMILIES  # noqa: E402

TRAJ_1 = Path("/work/shared/cobra/simple/traj_1.json")
FAMILIES = ["traj_1", *PATH_FAMILIES]


def traj_1_spec() -> tuple[TaskSpec, str]:
    """(traj_1's spec, how it was made: "import-cobra" or "by hand")."""
    try:
        from modsynth.engine.importers.cobra import convert_task
        raw = convert_task(json.loads(TRAJ_1.read_text()), lambda name, where: b"")
        if raw.get("paths"):
            return TaskSpec.model_validate(raw), "import-cobra"
    except Exception as e:  # the importer may not read follow goals yet
        print(f"    traj_1: import-cobra did not convert it ({type(e).__name__}: {str(e)[:120]}); built by hand",
              flush=True)
    xs = np.linspace(0.0, -0.5, 1000)
    return TaskSpec.model_validate({"name": "traj_1", "base_pose": {"position": [0, 0, 0], "rpy": [0, 0, 0]},
                                    "paths": [{"poses": [
                                        {"position": [float(x), 0.5, 0.5], "orientation_rpy": [0.0, 0.0, 0.0],
                                         "position_tolerance": 0.001, "orientation_tolerance": 0.001}
                                        for x in xs]}]}), "by hand"


def _pose_arrays(spec: dict, path: dict):
    """Positions (M, 3), rotations (M, 3, 3), oriented (M,), tol_p (M,), tol_o (M,) of a path (JSON)."""
    poses = path["poses"]
    P = np.array([p["position"] for p in poses], float)
    oriented = np.array([p.get("orientation_rpy") is not None for p in poses])
    R = Rotation.from_euler("xyz", [p["orientation_rpy"] or [0, 0, 0] for p in poses]).as_matrix()
    tp = np.array([p.get("position_tolerance") or spec.get("position_tolerance", 0.01) for p in poses])
    to = np.array([p.get("orientation_tolerance") or spec.get("orientation_tolerance", 0.0175) for p in poses])
    return P, R, oriented, tp, to


def recheck_follow(spec: dict, result: dict, files: dict) -> dict:
    """The independent figures of module doc over every follow segment of paths.json."""
    arm = Arm(spec, files["robot.urdf"], files["robot.srdf"], Path(tempfile.mkdtemp()))
    variants = result["modules"]["selected"] or result["modules"]["exported"]
    nominal = np.array([CATALOG["actuators"][v]["nominal_torque_nm"] for v in variants])
    out = {"dev_pose": 0.0, "dev_state": 0.0, "dev_mm": 0.0, "missing": 0, "misses": 0, "step_deg": 0.0,
           "clear_mm": math.inf, "touching": False, "tau": 0.0, "followed": 0, "duration_s": 0.0, "stalls": 0,
           "length_m": 0.0}
    for seg in json.loads(files["paths.json"])["segments"]:
        if seg.get("kind") != "follow":
            continue
        out["followed"] += 1
        path = spec["paths"][seg["path"]]
        P, R, oriented, tp, to = _pose_arrays(spec, path)
        M = len(P)
        pts = seg["points"]
        if not pts:
            out["missing"] += M
            continue
        Q = np.array([p["q"] for p in pts])
        s = np.array([p["pose"] for p in pts])
        T = [arm.tool_pose(q).homogeneous.copy() for q in Q]  # copies: tool_pose is pinocchio's data.oMf entry
        pos = np.array([m[:3, 3] for m in T])
        rot = np.array([m[:3, :3] for m in T])
        # the nominal at every state's path parameter: linear position, slerp rotation
        i0 = np.clip(np.floor(s).astype(int), 0, M - 2)
        u = s - i0
        Pn = (1 - u)[:, None] * P[i0] + u[:, None] * P[i0 + 1]
        Rn = np.array([Slerp([0, 1], Rotation.from_matrix(R[[i, i + 1]]))([w]).as_matrix()[0] for i, w in zip(i0, u)])
        dp = np.linalg.norm(pos - Pn, axis=1)
        ang = np.arccos(np.clip((np.einsum("kij,kij->k", rot, Rn) - 1) / 2, -1, 1))
        tpk, tok = np.minimum(tp[i0], tp[i0 + 1]), np.minimum(to[i0], to[i0 + 1])
        orik = oriented[i0] | oriented[i0 + 1]
        err = np.maximum(dp / tpk, np.where(orik, ang / tok, 0.0))
        out["dev_state"] = max(out["dev_state"], float(err.max()))
        at = {}
        for k, v in enumerate(s):
            if abs(v - round(v)) < 1e-9:
                at.setdefault(int(round(v)), k)
        out["missing"] += sum(i not in at for i in range(M))
        for i, k in at.items():
            e = max(np.linalg.norm(pos[k] - P[i]) / tp[i],
                    (math.acos(np.clip((np.trace(R[i].T @ rot[k]) - 1) / 2, -1, 1)) / to[i]) if oriented[i] else 0.0)
            out["dev_pose"] = max(out["dev_pose"], e)
            out["dev_mm"] = max(out["dev_mm"], 1e3 * float(np.linalg.norm(pos[k] - P[i])))
            out["misses"] += bool(tsl_misses(spec, path["poses"][i], pos[k], rot[k]))
        if len(Q) > 1:
            steps = np.abs(np.diff(Q, axis=0)).max(axis=1)
            out["step_deg"] = max(out["step_deg"], math.degrees(float(steps.max())))
            out["stalls"] += int(np.sum(steps < 1e-12))
        out["duration_s"] += float(pts[-1]["t"] - pts[0]["t"])
        out["length_m"] += float(np.sum(np.linalg.norm(np.diff(P, axis=0), axis=1)))
        for q in Q:
            d, touching = arm.clearance(q)
            out["clear_mm"] = min(out["clear_mm"], 1e3 * d)
            out["touching"] |= touching
        w = np.asarray(seg.get("wrench", [0.0] * 6), float)
        for p in pts:
            pq = pin_q(arm.model, p["q"])
            tau = pin.rnea(arm.model, arm.data, pq, np.asarray(p["qd"], float), np.asarray(p["qdd"], float))
            if np.any(w):
                J = pin.computeFrameJacobian(arm.model, arm.data, pq, arm.tool, pin.LOCAL_WORLD_ALIGNED)
                tau = tau - J.T @ w
            out["tau"] = max(out["tau"], float(np.max(np.abs(tau) / nominal)))
    return out


def make_task(family: str, seed: int):
    """(spec, witness DoF, a note)."""
    if family == "traj_1":
        spec, how = traj_1_spec()
        return spec, 3, how
    stats: dict = {}
    t0 = time.perf_counter()
    spec, dh, Q = PATH_FAMILIES[family].task(seed, stats)
    wf = stats.get("witness_follow", {})
    return spec, len(dh), (f"witness in {time.perf_counter() - t0:.1f} s, {stats['tries']} tries, "
                           f"engine follow of the witness: {'ok' if wf.get('ok') else wf.get('reason')}, "
                           f"max joint change {np.abs(Q[-1] - Q[0]).max():.2f} rad, "
                           f"{len(spec.paths[0].poses)} poses, r {spec.paths[0].poses[0].position_tolerance * 1e3:.2f} mm")


def run_one(family: str, seed: int, time_limit: float) -> dict:
    spec, witness, note = make_task(family, seed)
    spec = spec.model_copy(update={"time_limit_s": time_limit})
    t0 = time.perf_counter()
    out = run_design(spec)
    secs = time.perf_counter() - t0
    r = out.result
    checks = "".join(k[0].upper() if c["ok"] else k[0] for k, c in r.get("checks", {}).items())
    segs = r.get("planning", {}).get("segments", [])
    fol = [s for s in segs if s.get("kind") == "follow"]
    row = {"family": family, "seed": seed, "witness": witness, "dof": r.get("dof"), "status": r["status"],
           "checks": checks or "-", "follows": f"{sum(bool(s.get('ok')) for s in fol)}/{len(spec.paths)}",
           "seconds": secs, "reason": r.get("reason"), "note": note,
           "segment_reasons": [s.get("reason") for s in segs if not s.get("ok")]}
    if "paths.json" in out.artifacts and "robot.urdf" in out.artifacts and r.get("modules"):
        try:
            row.update(recheck_follow(spec.model_dump(mode="json"), r, out.artifacts))
        except Exception as e:  # a re-check that cannot run is reported, not hidden
            row["recheck_error"] = f"{type(e).__name__}: {str(e)[:200]}"
    return row


def _fmt(row: dict) -> str:
    if "dev_pose" not in row:
        rc = "  no follow re-check" + (f" ({row['recheck_error']})" if "recheck_error" in row else "")
    else:
        clear = "-" if math.isinf(row["clear_mm"]) else f"{row['clear_mm']:.1f}" + ("*" if row["touching"] else "")
        rc = (f" {row['dev_pose']:8.3f} {row['dev_state']:9.3f} {row['dev_mm']:7.3f} "
              f"{row['missing'] + row['misses']:5d} {row['step_deg']:6.3f} {row['stalls']:6d} {clear:>7s} {row['tau']:6.3f} "
              f"{row['duration_s']:8.2f} {row['length_m']:6.3f}")
    return (f"{row['family']:20s} {row['seed']:4d} {row['witness']:7d} {str(row['dof']):>4s} {row['status']:>10s} "
            f"{row['checks']:>6s} {row['follows']:>7s} {row['seconds']:7.1f}" + rc)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--first-seed", type=int, default=0)
    ap.add_argument("--families", default=",".join(FAMILIES))
    ap.add_argument("--time-limit", type=float, default=300.0, help="each design's time_limit_s [s]")
    ap.add_argument("--json", help="also write the rows to this file")
    args = ap.parse_args()
    families = args.families.split(",")
    rows = []
    print(f"{'family':20s} {'seed':>4s} {'witness':>7s} {'dof':>4s} {'status':>10s} {'checks':>6s} "
          f"{'follows':>7s} {'s':>7s} {'dev@pose':>8s} {'dev@state':>9s} {'dev mm':>7s} {'miss':>5s} "
          f"{'step°':>6s} {'stalls':>6s} {'clear':>7s} {'tau':>6s} {'dur s':>8s} {'len m':>6s}", flush=True)
    for family in families:
        seeds = [0] if family == "traj_1" else range(args.first_seed, args.first_seed + args.seeds)
        for seed in seeds:
            try:
                row = run_one(family, seed, args.time_limit)
            except Exception as e:  # a task the generator cannot make, or an engine exception
                row = {"family": family, "seed": seed, "witness": 0, "dof": None, "status": "error",
                       "checks": "-", "follows": "-", "seconds": 0.0, "reason": f"{type(e).__name__}: {e}",
                       "note": "", "segment_reasons": []}
            rows.append(row)
            print(_fmt(row), flush=True)
            print(f"    {row['note']}", flush=True)
            if row["status"] != "succeeded":
                print(f"    reason: {str(row['reason'])[:400]}", flush=True)
                for why in row["segment_reasons"]:
                    print(f"    segment: {str(why)[:300]}", flush=True)
    print(f"\n{'family':20s} {'dof<=witness':>12s} {'succeeded':>9s} {'within tol':>10s} {'mean s':>7s} {'max s':>7s}")
    for family in families:
        fr = [r for r in rows if r["family"] == family]
        ok = sum(r["dof"] is not None and r["dof"] <= r["witness"] and r["status"] == "succeeded" for r in fr)
        within = sum("dev_pose" in r and r["dev_pose"] <= 1.0 and r["missing"] + r["misses"] == 0 for r in fr)
        print(f"{family:20s} {ok:>6d}/{len(fr):<5d} {sum(r['status'] == 'succeeded' for r in fr):9d} "
              f"{within:10d} {sum(r['seconds'] for r in fr) / len(fr):7.1f} {max(r['seconds'] for r in fr):7.1f}")
    if args.json:
        Path(args.json).write_text(json.dumps(rows, indent=1, default=str))


if __name__ == "__main__":
    main()
