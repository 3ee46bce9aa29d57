"""The whole job through the CLI, timed from process start to result written (issue 21).

Tasks (bench/whole_job_tasks.py): the paper case, CoBRA PTP_2 and PTP_3; three tasks
to refuse (a TSL inside a box, one beyond any arm of the bounds, one whose reaching arms
the catalog cannot hold); and the witness tasks of every family of tests/witness.py
(bench/buildable.py's and the 5- and 6-joint ones).  Each task runs as
``python -m modsynth.worker.cli design SPEC --out DIR`` in its own process, its progress
lines read as they come (bench/eta.py: the ETA a client would see at 20 % of the job
against the time actually left, printed after the tables).

Per task, one row: the wall time, split by what result.json gives (``seconds`` of the
engine, and "out s", the rest of the wall time: interpreter start, imports, the files
and views written; ``search[*].seconds``, the continuous DoF search; ``buildable_search[*].seconds``
per DoF; every key of a ``stage_seconds``/``timings`` dict, as columns, "-" where a row
has none), the designs checked, the DoF against the witness's, the checks (R reach,
C clearance, T torque, M motion; upper case = ok), the status, the independent re-check
of a succeeded design (tests/job_reference.py) and the 1-min load average at the start.

The baseline is the issue's acceptance target, printed with PASS/FAIL beside each family
and fixed task: families mean <= 10 s, max <= 30 s, DoF <= the witness's in >= 90 %;
the paper case <= 5 s at <= 2 DoF, every check ok; PTP_2/PTP_3 <= 15 s at <= 4/3 DoF;
refusals "infeasible" in <= 3 s.  ``--baseline-ref REV`` also runs every task with the
engine of an older revision (``git archive`` into a temporary directory, the same venv,
``PYTHONPATH`` pointing there) and prints the ratio of the wall times.

The witnesses are made with the working tree's tests/witness.py and engine, and cached
(``--cache``) under a key of tests/witness.py's text and the family, not the engine: a
before/after pair runs the same tasks even when the engine's own acceptance changed in
between.  ``--ref REV`` runs the tasks with REV's tree instead of the working tree;
``--summarize JSON`` prints the tables of a ``--json`` file (a stopped run, SIGINT or
SIGTERM, prints them too).

Usage: python bench/whole_job.py [--seeds 10] [--first-seed 0] [--families a,b]
       [--skip-fixed] [--timeout 300] [--json FILE] [--baseline-ref REV] [--ref REV]
       python bench/whole_job.py --summarize FILE.json
"""
from __future__ import annotations

import argparse
import hashlib
import json
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path
from statistics import mean
from typing import Optional

sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))

from bench.machine import score as machine_score  # noqa: E402
from bench.eta import eta_at, read_progress, table as eta_table  # noqa: E402
from bench.whole_job_tasks import ROOT, Task, family_task, fixed_tasks, refusal_tasks  # noqa: E402
from tests.job_reference import recheck_job  # noqa: E402
from tests.witness import ALL_FAMILIES  # noqa: E402

FAMILY_MEAN, FAMILY_MAX, FAMILY_DOF_SHARE = 10.0, 30.0, 0.9
FIXED_TARGET = {"paper": 5.0, "PTP_2": 15.0, "PTP_3": 15.0}
REFUSE_TARGET = 3.0
STAGE_DICTS = ("stage_seconds", "timings")


def _without_nulls(v):
    """``v`` (JSON) with every null-valued object key left out, at any depth."""
    if isinstance(v, dict):
        return {k: _without_nulls(x) for k, x in v.items() if x is not None}
    return [_without_nulls(x) for x in v] if isinstance(v, list) else v


def run_cli(spec: dict, timeout: float, code_root: Path = ROOT) -> tuple[float, Optional[dict], dict, str]:
    """(wall seconds, result.json or None, the design's files, stderr tail) of one
    ``modsynth design`` run of ``spec`` with the engine at ``code_root``; result None
    when the run passed ``timeout`` (its process group is killed) or wrote nothing."""
    work = Path(tempfile.mkdtemp(prefix="whole_job."))
    # without the null fields (every one a default): an older tree's spec refuses a field it lacks
    (work / "spec.json").write_text(json.dumps(_without_nulls(spec)))
    env = dict(os.environ, PYTHONPATH=str(code_root))
    cli = "modsynth.worker.cli" if (code_root / "modsynth").is_dir() else "worker.cli"  # a tree before the rename
    cmd = [sys.executable, "-m", cli, "design", str(work / "spec.json"), "--out", str(work / "out")]
    try:
        return _run(cmd, work, env, timeout, code_root)
    finally:
        shutil.rmtree(work, ignore_errors=True)


def _run(cmd: list[str], work: Path, env: dict, timeout: float,
         code_root: Path) -> tuple[float, Optional[dict], dict, str]:
    """:func:`run_cli` in ``work`` (its files are read before ``work`` is removed); the
    result gets ``_progress``, the CLI's progress lines with their times (bench/eta.py)."""
    t0 = time.perf_counter()
    proc = subprocess.Popen(cmd, cwd=code_root, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                            text=True, start_new_session=True)
    lines: list[tuple[float, str]] = []
    pump = threading.Thread(target=lambda: lines.extend((time.perf_counter() - t0, ln.rstrip("\n"))
                                                        for ln in proc.stderr), daemon=True)
    pump.start()
    try:
        proc.wait(timeout=timeout)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()
        return time.perf_counter() - t0, None, {}, "timeout"
    except BaseException:  # stopped (SIGINT, SIGTERM): its design run stops too
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()
        raise
    wall = time.perf_counter() - t0
    pump.join(10)
    progress, other = read_progress(lines)
    err = "\n".join(other).strip()[-300:]
    out = work / "out"
    if not (out / "result.json").exists():
        return wall, None, {}, err
    files = {p.name: p.read_text() for p in out.iterdir() if p.is_file() and p.suffix in (".urdf", ".srdf", ".json")}
    return wall, {**json.loads(files["result.json"]), "_progress": progress}, files, err


def _checks(r: dict) -> str:
    return "".join(k[0].upper() if c["ok"] else k[0] for k, c in r.get("checks", {}).items()) or "-"


def run_task(task: Task, timeout: float, code_root: Path = ROOT) -> dict:
    """The row of one task (module doc)."""
    row = {"task": task.name, "kind": task.kind, "seed": task.seed, "witness": task.witness,
           "gen": task.gen, "load": os.getloadavg()[0]}
    if not task.spec:  # no witness arm was found for this seed
        return {**row, "status": "no witness", "wall": None, "reason": task.gen.get("error", "")}
    wall, r, files, err = run_cli(task.spec, timeout, code_root)
    row["wall"] = round(wall, 2)
    if r is None:
        return {**row, "status": "timeout" if err == "timeout" else "error", "reason": err}
    stages = next((r[k] for k in STAGE_DICTS if isinstance(r.get(k), dict)), {})
    bs = r.get("buildable_search", [])
    row.update(status=r["status"], dof=r.get("dof"), checks=_checks(r), reason=r.get("reason") or "",
               engine_s=r.get("seconds"), dof_search_s=sum(s.get("seconds") or 0.0 for s in r.get("search", [])),
               per_dof={str(b["dof"]): b["seconds"] for b in bs},
               designs=sum(b.get("designs_checked", 0) for b in bs), progress=r.get("_progress", []),
               eta=eta_at(r.get("_progress", [])),
               stages={k: v for k, v in stages.items() if isinstance(v, (int, float))}, recheck="-",
               # each design checked: "dof:source:failed check" (accepted: "ok"), in the order checked
               candidates=[f"{c.get('dof')}:{c.get('source')}:{'ok' if c.get('accepted') else (c.get('failed') or {}).get('check')}"
                           for c in r.get("candidates", [])],
               # the as-built step that made the accepted design buildable
               as_built_step=((r.get("as_built") or {}).get("attempts") or [{}])[-1].get("step"))
    if r["status"] == "succeeded":
        tmp = Path(tempfile.mkdtemp(prefix="whole_job_recheck."))
        try:
            recheck_job(task.spec, r, files, tmp)
            row["recheck"] = "ok"
        except (AssertionError, KeyError) as e:
            row["recheck"] = f"FAILED {str(e)[:60]}"
        finally:
            shutil.rmtree(tmp, ignore_errors=True)
    return row


def _f(x: Optional[float], w: int = 6) -> str:
    return f"{x:{w}.1f}" if isinstance(x, (int, float)) else f"{'-':>{w}s}"


HEAD = (f"{'task':22s} {'seed':>4s} {'wit':>3s} {'dof':>3s} {'status':>10s} {'chk':>4s} {'wall s':>6s} "
        f"{'eng s':>6s} {'out s':>6s} {'dofs s':>6s} {'per DoF s':18s} {'dsgn':>4s} {'load':>5s}  recheck")


def row_line(r: dict) -> str:
    per = ",".join(f"{k}:{v:.1f}" for k, v in r.get("per_dof", {}).items()) or "-"
    seed = "-" if r["seed"] is None else str(r["seed"])
    return (f"{r['task']:22s} {seed:>4s} {str(r['witness'] or '-'):>3s} {str(r.get('dof') or '-'):>3s} "
            f"{r['status']:>10s} {r.get('checks', '-'):>4s} {_f(r['wall'])} {_f(r.get('engine_s'))} "
            f"{_f(r['wall'] - r['engine_s'] if r.get('engine_s') is not None else None)} "
            f"{_f(r.get('dof_search_s'))} {per:18s} {str(r.get('designs', '-')):>4s} {r['load']:5.2f}  "
            f"{r.get('recheck', '-')}")


def stage_table(rows: list[dict]) -> list[str]:
    """The rows' stage_seconds/timings keys as columns ('-' where a row lacks one)."""
    keys = sorted({k for r in rows for k in r.get("stages", {})})
    if not keys:
        return [f"per-stage seconds: no task's result.json has {' or '.join(STAGE_DICTS)}: every stage column is -"]
    w = {k: max(len(k), 6) for k in keys}
    out = ["per-stage seconds (result.json's " + " / ".join(STAGE_DICTS) + "):",
           f"{'task':22s} {'seed':>4s} " + " ".join(f"{k:>{w[k]}s}" for k in keys)]
    for r in rows:
        st = r.get("stages", {})
        out.append(f"{r['task']:22s} {str(r['seed'] if r['seed'] is not None else '-'):>4s} "
                   + " ".join(_f(st.get(k), w[k]) for k in keys))
    return out


def _verdict(ok: bool) -> str:
    return "PASS" if ok else "FAIL"


def summary(rows: list[dict], base: Optional[dict[tuple, float]] = None) -> list[str]:
    """Per family and fixed task: the figures, the issue's target and PASS/FAIL; per
    refusal task: status, seconds, reason; with a baseline run, the wall-time ratios."""
    families = list(dict.fromkeys(r["kind"] for r in rows if r["kind"] not in ("fixed", "refuse")))
    out = [] if not families else [f"\n{'family':22s} {'dof<=wit':>8s} {'succ':>5s} {'rechk':>5s} {'mean s':>6s} {'max s':>6s}  "
           f"target (mean<={FAMILY_MEAN:.0f} s, max<={FAMILY_MAX:.0f} s, dof<=wit in >={FAMILY_DOF_SHARE:.0%})"]
    for fam in families:
        fr = [r for r in rows if r["kind"] == fam]
        good = sum(r["status"] == "succeeded" and r.get("dof") is not None and r["dof"] <= r["witness"] for r in fr)
        walls = [r["wall"] for r in fr if r["wall"] is not None]  # a timeout counts at its timeout
        mn, mx = (mean(walls), max(walls)) if walls else (None, None)
        ok = bool(walls) and mn <= FAMILY_MEAN and mx <= FAMILY_MAX and good >= FAMILY_DOF_SHARE * len(fr)
        timeouts = sum(r["status"] == "timeout" for r in fr)
        out.append(f"{fam:22s} {good:4d}/{len(fr):<3d} {sum(r['status'] == 'succeeded' for r in fr):5d} "
                   f"{sum(r.get('recheck') == 'ok' for r in fr):5d} {_f(mn)} {_f(mx)}  {_verdict(ok)}"
                   + (f" ({timeouts} timeout{'s' * (timeouts > 1)}: mean and max are lower bounds)" if timeouts else ""))
    fixed = [r for r in rows if r["kind"] == "fixed"]
    if fixed:
        out.append(f"\n{'fixed task':22s} {'dof':>3s} {'max':>3s} {'status':>10s} {'chk':>4s} {'wall s':>6s}  target")
    for r in fixed:
        t = FIXED_TARGET[r["task"]]
        ok = (r["status"] == "succeeded" and r["wall"] <= t and r.get("dof") is not None and r["dof"] <= r["witness"]
              and r.get("checks") == "RCTM")
        out.append(f"{r['task']:22s} {str(r.get('dof') or '-'):>3s} {r['witness']:3d} {r['status']:>10s} "
                   f"{r.get('checks', '-'):>4s} {_f(r['wall'])}  <= {t:.0f} s, dof <= {r['witness']}, RCTM: {_verdict(ok)}")
    refuse = [r for r in rows if r["kind"] == "refuse"]
    if refuse:
        out.append(f"\n{'refusal task':22s} {'status':>10s} {'wall s':>6s}  target   reason (first 120 chars)")
    for r in refuse:
        ok = r["status"] == "infeasible" and r["wall"] is not None and r["wall"] <= REFUSE_TARGET
        out.append(f"{r['task']:22s} {r['status']:>10s} {_f(r['wall'])}  {_verdict(ok)}     "
                   f"{r.get('reason', '')[:120]}")
    if base:
        out.append(f"\n{'task':22s} {'seed':>4s} {'base s':>7s} {'this s':>7s} {'ratio':>6s}  (base / this: > 1 is faster)")
        for r in rows:
            b = base.get((r["task"], r["seed"]))
            if b is not None and r["wall"]:
                out.append(f"{r['task']:22s} {str(r['seed'] if r['seed'] is not None else '-'):>4s} "
                           f"{b:7.1f} {r['wall']:7.1f} {b / r['wall']:6.2f}")
    return out


def baseline_root(rev: str) -> Path:
    """The tree of ``rev`` exported (``git archive``, no change to the repository) into a
    temporary directory."""
    dest = Path(tempfile.mkdtemp(prefix=f"whole_job_base_{rev[:12]}."))
    archive = subprocess.run(["git", "-C", str(ROOT), "archive", rev], check=True, capture_output=True).stdout
    subprocess.run(["tar", "-x", "-C", str(dest)], input=archive, check=True)
    return dest


def engine_state() -> str:
    """HEAD, the changed engine files and a digest of every engine/*.py as it is now."""
    git = ["git", "-C", str(ROOT)]
    head = subprocess.run([*git, "rev-parse", "--short", "HEAD"], capture_output=True, text=True).stdout.strip()
    dirty = subprocess.run([*git, "status", "--short", "engine"], capture_output=True, text=True).stdout
    digest = hashlib.sha256(b"".join(p.read_bytes() for p in sorted((ROOT / "engine").rglob("*.py")))).hexdigest()
    return f"HEAD {head}  engine changes: {' '.join(dirty.split()) or 'none'}  engine/*.py digest {digest[:12]}"


def tasks(args: argparse.Namespace, cache: Optional[Path]):
    """The tasks in run order: fixed, refusals, then the families seed by seed (every
    family gets its seed k before any gets k + 1), each witness made just before its run."""
    if not args.skip_fixed:
        yield from fixed_tasks()
        yield from refusal_tasks()
    fams = [f for f in args.families.split(",") if f]
    unknown = [f for f in fams if f not in ALL_FAMILIES]
    if unknown:
        raise SystemExit(f"unknown families {unknown}; known: {', '.join(ALL_FAMILIES)}")
    for seed in range(args.first_seed, args.first_seed + args.seeds):
        for fam in fams:
            yield family_task(fam, seed, cache)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--first-seed", type=int, default=0)
    ap.add_argument("--families", default=",".join(ALL_FAMILIES), help=f"comma-separated, of {', '.join(ALL_FAMILIES)}")
    ap.add_argument("--skip-fixed", action="store_true", help="skip the paper, PTP and refusal tasks")
    ap.add_argument("--timeout", type=float, default=300.0, help="per task [s]; past it the row's status is timeout")
    ap.add_argument("--json", help="write the rows to this file (rewritten after every task)")
    ap.add_argument("--cache", default=os.path.join(tempfile.gettempdir(), "whole_job_witnesses"),
                    help="witness cache directory ('' for none)")
    ap.add_argument("--baseline-ref", help="also run every task with this revision's engine and print the ratio")
    ap.add_argument("--ref", help="run the tasks with this revision's tree (git archive) instead of the working tree")
    ap.add_argument("--summarize", metavar="JSON", help="run nothing: print the tables of the rows in JSON (--json's)")
    args = ap.parse_args()
    if args.summarize:
        tables(json.loads(Path(args.summarize).read_text()))
        return
    signal.signal(signal.SIGTERM, signal.default_int_handler)  # a stopped run still prints its tables
    cache = Path(args.cache) if args.cache else None
    base_root = baseline_root(args.baseline_ref) if args.baseline_ref else None
    root = baseline_root(args.ref) if args.ref else ROOT
    try:
        run_all(args, cache, root, base_root)
    finally:
        for tree in {root, base_root} - {ROOT, None}:
            shutil.rmtree(tree, ignore_errors=True)


def run_all(args: argparse.Namespace, cache: Optional[Path], root: Path, base_root: Optional[Path]) -> None:
    """Run and print every row, then the tables of the module doc."""
    print(f"# start {time.strftime('%Y-%m-%d %H:%M:%S %Z')}  {engine_state()}  cpus {os.cpu_count()}  "
          f"timeout {args.timeout:.0f} s" + (f"  tasks run with the tree of {args.ref}" if args.ref else ""), flush=True)
    print(f"# {machine_score()}", flush=True)
    print(HEAD, flush=True)
    rows: list[dict] = []
    try:
        for task in tasks(args, cache):
            row = run_task(task, args.timeout, root)
            rows.append(row)
            print(row_line(row), flush=True)
            if row["status"] not in ("succeeded",) and row["kind"] != "refuse":
                print(f"    reason: {row.get('reason', '')[:300]}", flush=True)
            if base_root is not None:
                row["baseline"] = run_task(task, args.timeout, base_root)
                b = row["baseline"]
                print(f"    baseline {args.baseline_ref}: {b['status']} dof {b.get('dof')} in {_f(b['wall'])} s", flush=True)
            if args.json:
                Path(args.json).write_text(json.dumps(rows, indent=1))
    except KeyboardInterrupt:
        print(f"# stopped after {len(rows)} tasks", flush=True)
    print(f"# end {time.strftime('%Y-%m-%d %H:%M:%S %Z')}  {engine_state()}")
    tables(rows)


def tables(rows: list[dict]) -> None:
    """Print the per-stage table, the summaries and the witness generation of ``rows``."""
    base = {(r["task"], r["seed"]): r["baseline"]["wall"] for r in rows if r.get("baseline")}
    print("\n" + "\n".join(stage_table(rows)))
    print("\n".join(summary(rows, base) + eta_table(rows)))
    gens = [r for r in rows if r["gen"]]
    if gens:
        print(f"\n{'witness':22s} {'seed':>4s} {'tries':>5s} {'gen s':>6s}  rejected")
        for r in gens:
            g = r["gen"]
            print(f"{r['task']:22s} {r['seed']:4d} {g.get('tries', 0):5d} {_f(g.get('seconds'))}  "
                  f"{json.dumps(g.get('rejected', {}))}{' (cached)' if g.get('cached') else ''}")


if __name__ == "__main__":
    main()
