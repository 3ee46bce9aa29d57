"""Timed motion of the pipeline: each segment beside its bound and today's rest-to-rest timing, re-checked.

For each task (default: the paper case and CoBRA PTP_2 and PTP_3 from examples/, and
the buildable bench tasks: ``--buildable-seeds`` seeds of every tests/witness.py family,
built as bench/buildable.py builds them; more task files can be given as arguments)
the pipeline designs the arm (``engine.pipeline.run_design``: its planning stage times
every segment with ``engine.motion.timing.time_optimal`` under the velocity, acceleration and
nominal-torque limits).  From the job's own files (result.json, paths.json, robot.urdf,
robot.srdf) it prints per segment

* the velocity bound (the largest joint distance along the timed path over its velocity
  limit) and the velocity-and-acceleration bound along the same path (every monotone run
  of every joint a rest-to-rest bang-bang move; computed here, not by the timing code);
* the duration, its ratio to that bound (acceptance: <= 1.25), and today's duration:
  the planner's polyline with a rest at every waypoint (``engine.motion.timing.time_parameterize``);
* the re-check of the timed trajectory by code apart from the timing code
  (tests/job_reference.py: pinocchio and python-fcl on the URDF's own collision
  geometry, the SRDF's enabled pairs by coal): the joint step between samples (<= 1
  deg, so the check is dense), the least clearance over every sample (>= delta, no
  enabled pair touching), velocities and accelerations within the limits (the samples'
  and finite differences of the samples), and torques within the catalog's nominal
  torques (pinocchio RNEA on the exported URDF, not on the timing's model); and the
  whole job's four checks by ``recheck_job``.

Then the total cycle time (rest at every TSL) beside today's, and the worst
segment/bound ratio per task.

Run: python bench/timing.py [extra_task.json ...] [--only-extra] [--buildable-seeds 1] [--families ...]
"""
from __future__ import annotations

import argparse
import json
import math
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import pinocchio as pin  # noqa: E402

from modsynth.engine.spec import TaskSpec  # noqa: E402
from tests.job_reference import CATALOG, Arm, recheck_job  # noqa: E402
from tests.modules_helpers import pin_q  # noqa: E402
from tests.witness import FAMILIES, witness_task as _witness  # noqa: E402
from modsynth.engine.pipeline import run_design  # noqa: E402
from modsynth.engine.motion.timing import time_parameterize  # noqa: E402

TASKS = ["examples/paper_case.json", "examples/cobra_PTP_2.json", "examples/cobra_PTP_3.json"]
RATIO = 1.25  # acceptance: duration <= RATIO x the velocity-and-acceleration bound


def witness_task(n: int, N: int, position_only: bool, boxes: int, seed: int) -> TaskSpec:
    """The buildable bench task of one family and seed (as bench/buildable.py builds it)."""
    return _witness(n, N, seed, position_only, boxes)[0]


def bounds(q: np.ndarray, vmax: np.ndarray, amax: np.ndarray) -> tuple[float, float]:
    """(velocity bound, velocity-and-acceleration bound) [s] of samples q (M, n)."""
    v_bound, va_bound = 0.0, 0.0
    for j in range(q.shape[1]):
        d = np.diff(q[:, j])
        d = d[d != 0.0]
        v_bound = max(v_bound, float(np.sum(np.abs(d))) / vmax[j])
        total, run, sign = 0.0, 0.0, 0.0
        for x in d:  # split at every reversal: the joint is at rest there
            if sign and np.sign(x) != sign:
                total += _bang_bang(run, vmax[j], amax[j])
                run = 0.0
            sign, run = np.sign(x), run + abs(x)
        total += _bang_bang(run, vmax[j], amax[j])
        va_bound = max(va_bound, total)
    return v_bound, va_bound


def _bang_bang(D: float, v: float, a: float) -> float:
    if D <= 0:
        return 0.0
    return D / v + v / a if D >= v * v / a else 2.0 * math.sqrt(D / a)


def recheck(seg: dict, Q: np.ndarray, arm: Arm, vmax, amax, tau_lim) -> dict:
    """The independent checks of one timed segment; returns the measured extremes."""
    t = np.array([p["t"] for p in seg["points"]])
    q = np.array([p["q"] for p in seg["points"]])
    qd = np.array([p["qd"] for p in seg["points"]])
    qdd = np.array([p["qdd"] for p in seg["points"]])
    dt = np.diff(t)
    v_fd = np.diff(q, axis=0) / dt[:, None]
    a_fd = np.diff(v_fd, axis=0) / (0.5 * (dt[1:] + dt[:-1]))[:, None]
    model, data = arm.model, arm.data
    iv = [model.idx_vs[model.getJointId(nm)] for nm in seg["joint_names"]]
    tau = np.zeros_like(q)
    for k in range(len(q)):
        v, a = np.zeros(model.nv), np.zeros(model.nv)
        v[iv], a[iv] = qd[k], qdd[k]
        tau[k] = np.asarray(pin.rnea(model, data, pin_q(model, q[k]), v, a))[iv]
    clear = [arm.clearance(x) for x in q]
    return {
        "step_deg": math.degrees(float(np.max(np.abs(np.diff(q, axis=0))))),
        "touching": any(c[1] for c in clear),
        "clearance": min(c[0] for c in clear),
        "v": float(max(np.max(np.abs(qd) / vmax), np.max(np.abs(v_fd) / vmax))),
        "a": float(max(np.max(np.abs(qdd) / amax), np.max(np.abs(a_fd) / amax))),
        "tau": float(np.max(np.abs(tau) / tau_lim)),
        "rest": bool(np.all(qd[0] == 0) and np.all(qd[-1] == 0)),
        "ends": bool(np.allclose(q[0], Q[seg["from"]], atol=1e-9)),
    }


def run_task(name: str, spec: TaskSpec, save: Path | None = None) -> tuple[float, float, float, bool]:
    """Design, print; returns (cycle time, today's cycle time, the largest duration over
    bound ratio, all checks met)."""
    t0 = time.perf_counter()
    out = run_design(spec)
    res = out.result
    print(f"\n{name}: design {res['status']} in {time.perf_counter() - t0:.1f} s"
          + (f", {res['dof']} DoF, units {res['modules'].get('selected')}" if res["status"] == "succeeded" else
             f": {res.get('reason')}"), flush=True)
    if save is not None:
        save.mkdir(parents=True, exist_ok=True)
        (save / f"{name.replace(' ', '_')}.json").write_text(json.dumps(
            {"spec": spec.model_dump(mode="json"), "result": res, "artifacts": out.artifacts}))
    if res["status"] != "succeeded":
        return 0.0, 0.0, 0.0, False
    tmp = Path(tempfile.mkdtemp())
    spec_doc = spec.model_dump(mode="json")
    try:
        recheck_job(spec_doc, res, out.artifacts, tmp)
        job = "met"
    except AssertionError as e:
        job = f"NOT met ({str(e)[:80]})"
    arm = Arm(spec_doc, out.artifacts["robot.urdf"], out.artifacts["robot.srdf"], tmp)
    planning = res["planning"]
    Q = np.array(planning["joint_values"])
    act = CATALOG["actuators"]
    variants = res["modules"]["selected"]
    vmax = np.array([act[v]["no_load_speed_rpm"] * 2 * math.pi / 60 for v in variants])
    amax = np.broadcast_to(np.asarray(spec.planning.acceleration_limit, dtype=float), vmax.shape)
    tau_lim = np.array([act[v]["nominal_torque_nm"] for v in variants])
    print(f"  {'seg':5s} {'wp':>3s} {'v bound':>8s} {'v+a bound':>9s} {'duration':>9s} {'ratio':>6s} "
          f"{'today':>8s}  re-check: step, clearance, |v|/v, |a|/a, |tau|/nom, rest   method")
    total = today = worst = 0.0
    ok_all = planning["ok"] and job == "met"
    for seg in json.loads(out.artifacts["paths.json"])["segments"]:
        if "reason" in seg:
            print(f"  {seg['from']}->{seg['to']}: not planned: {seg['reason']}")
            ok_all = False
            continue
        q = np.array([p["q"] for p in seg["points"]])
        vb, vab = bounds(q, vmax, amax)
        dur = seg["duration_s"]
        old = float(time_parameterize(np.array(seg["waypoints"]), vmax, amax)[0][-1])
        chk = recheck(seg, Q, arm, vmax, amax, tau_lim)
        met = (dur <= RATIO * vab + 1e-9 and chk["step_deg"] <= 1.0 + 1e-9 and not chk["touching"]
               and chk["clearance"] >= spec.safety_margin - 1e-6 and chk["v"] <= 1 + 1e-6 and chk["a"] <= 1 + 1e-6
               and chk["tau"] <= 1 + 1e-6 and chk["rest"] and chk["ends"])
        ok_all &= met
        worst = max(worst, dur / vab if vab else 1.0)
        total += dur
        today += old
        print(f"  {seg['from']}->{seg['to']}  {len(seg['waypoints']):3d} {vb:7.2f}s {vab:8.2f}s {dur:8.2f}s "
              f"{dur / vab if vab else 1.0:5.2f}x {old:7.2f}s  {chk['step_deg']:.2f} deg, "
              f"{chk['clearance'] * 1e3:.1f} mm{' TOUCHING' if chk['touching'] else ''}, {chk['v']:.3f}, "
              f"{chk['a']:.3f}, {chk['tau']:.3f}, {'rest' if chk['rest'] else 'MOVING'}   "
              f"{seg['timing']['method']}{'' if met else '   NOT MET'}")
    print(f"  cycle time (rest at every TSL): {total:.2f} s, today's (rest at every waypoint) {today:.2f} s "
          f"({total / today if today else 1.0:.2f}x); job re-check (tests/job_reference.py) {job}; "
          f"all checks {'met' if ok_all else 'NOT met'}", flush=True)
    return total, today, worst, ok_all


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("tasks", nargs="*", help="more task files")
    p.add_argument("--only-extra", action="store_true", help="skip the default tasks")
    p.add_argument("--buildable-seeds", type=int, default=1,
                   help="seeds per family of the buildable bench tasks (tests/witness.py FAMILIES, as "
                        "bench/buildable.py builds them); 0: none")
    p.add_argument("--families", default=",".join(FAMILIES), help="buildable families")
    p.add_argument("--save", type=Path, help="write each task's spec, result and files here")
    args = p.parse_args()
    files = ([] if args.only_extra else [ROOT / t for t in TASKS]) + [Path(t) for t in args.tasks]
    tasks = [(f.name, lambda f=f: TaskSpec.model_validate(json.loads(f.read_text()))) for f in files]
    tasks += [(f"{fam} seed {seed}", lambda fam=fam, seed=seed: witness_task(*FAMILIES[fam], seed))
              for fam in args.families.split(",") if args.buildable_seeds for seed in range(args.buildable_seeds)]
    rows = [(name, *run_task(name, make(), args.save)) for name, make in tasks]
    print(f"\n{'task':30s} {'cycle time':>10s} {'today':>8s} {'ratio':>6s} {'worst seg/bound':>15s}  checks")
    for name, total, today, worst, ok in rows:
        print(f"{name:30s} {total:9.2f}s {today:7.2f}s {total / today if today else 0:5.2f}x {worst:14.2f}x  "
              f"{'met' if ok else 'NOT met'}")
    print(f"all tasks: {'met' if all(r[-1] for r in rows) else 'NOT met'}")


if __name__ == "__main__":
    main()
