"""``modsynth plan`` and ``modsynth remap``: the planning and mapping jobs on a result directory.

    modsynth plan OUTDIR --targets FILE [--obstacles FILE] [--out DIR]
    modsynth remap OUTDIR --catalog FILE [--out DIR]

OUTDIR is what ``modsynth design --out`` wrote: ``result.json`` and ``spec.json`` (give
``--spec`` for a directory without one).  ``plan`` re-plans the as-built arm for new targets
(:func:`engine.replan.replan`): FILE is a list shaped like ``task_locations``, or the body of
``POST /designs/{id}/plans`` (``{"task_locations": [...], "obstacles": [...]}``); it writes
``plan.json`` and ``paths.json`` to ``--out`` (default ``OUTDIR/plan``).  ``remap`` maps the
design to another catalog (:func:`engine.remap.remap`): FILE is the catalog (merged over the
default, ``null`` removes a key); it writes a design revision (``result.json``, ``spec.json``,
``robot.urdf``, ``robot.srdf``, ``bom.json``, ``bom.csv``, ``paths.json``, ``viewer.html``,
``plots/``: what ``modsynth design --out`` writes) to ``--out``
(default ``OUTDIR/remap``).  Progress on stderr.  Exit codes: 0 done (every TSL reached and
segment planned / the catalog meets the task), 1 not (the reason is in the JSON and on
stderr), 2 invalid input.
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from pydantic import ValidationError

from modsynth.service.job_requests import MappingRequest, PlanRequest, RequestError, mapping_spec, plan_spec
from modsynth.engine.spec import format_validation_error
from modsynth.worker.cli_input import InputError, read_json


def _progress(quiet: bool):
    def report(stage: str, frac: float, msg: str) -> None:
        print(f"[{stage:9s} {100 * frac:5.1f}%] {msg}", file=sys.stderr, flush=True)
    return None if quiet else report


def _design(args: argparse.Namespace) -> tuple[dict, dict]:
    """(spec dict, result.json) of the result directory; InputError naming the file."""
    outdir = Path(args.outdir)
    result = read_json(str(outdir / "result.json"), "result")
    spec = read_json(args.spec or str(outdir / "spec.json"), "spec")
    if not isinstance(result, dict) or not isinstance(spec, dict):
        raise InputError(f"{outdir}: result.json and spec.json must hold JSON objects")
    return spec, result


def _out_dir(args: argparse.Namespace, default: str) -> Path:
    out = Path(args.out or Path(args.outdir) / default)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise InputError(f"--out {out}: cannot be used as the output directory: {e}")
    return out


def _validated(model, raw, where: str):
    try:
        return model.model_validate(raw)
    except ValidationError as e:
        raise InputError(f"{where}: invalid input:\n{format_validation_error(e)}")


def _fits(make, where: str):
    try:
        return make()
    except RequestError as e:
        raise InputError(f"{where}: {e}")


def _finish(status: str, reason: str, written: Path) -> int:
    print(f"{status} -> {written}", file=sys.stderr)
    if status != "succeeded":
        print(f"reason: {reason}", file=sys.stderr)
    return 0 if status == "succeeded" else 1


def cmd_plan(args: argparse.Namespace) -> int:
    from modsynth.engine.replan import replan

    spec_raw, result = _design(args)
    raw = read_json(args.targets, "targets")
    body = {"task_locations": raw} if isinstance(raw, list) else raw
    if args.obstacles:
        body = {**body, "obstacles": read_json(args.obstacles, "obstacles")}
    request = _validated(PlanRequest, body, args.targets)
    spec = _fits(lambda: plan_spec(spec_raw, request), args.targets)
    if not result.get("as_built"):
        raise InputError(f"{args.outdir}/result.json: the design has no as-built arm to plan for")
    out = _out_dir(args, "plan")
    doc, paths = replan(spec, result, progress=_progress(args.quiet))
    (out / "plan.json").write_text(json.dumps(doc, indent=2))
    (out / "paths.json").write_text(paths)
    return _finish(doc["status"], doc["reason"], out / "plan.json")


def cmd_remap(args: argparse.Namespace) -> int:
    from modsynth.engine.export.viewer import design_files, write_files
    from modsynth.engine.remap import remap

    spec_raw, result = _design(args)
    request = _validated(MappingRequest, {"catalog": read_json(args.catalog, "catalog")}, args.catalog)
    if not result.get("dh"):
        raise InputError(f"{args.outdir}/result.json: the design has no DH table to re-map")
    spec = _fits(lambda: mapping_spec(spec_raw, result["dof"], request), args.catalog)
    out = _out_dir(args, "remap")
    res = remap(spec, result, revision_of=str(Path(args.outdir).resolve()), progress=_progress(args.quiet))
    write_files(out, design_files(spec, res.result, res.artifacts))  # as `modsynth design --out`, views too
    return _finish(res.result["status"], res.result["reason"], out / "result.json")


def add_revision_commands(sub) -> None:
    """Register ``modsynth plan`` and ``modsynth remap`` on an argparse subparsers object."""
    p = sub.add_parser("plan", help="re-plan a designed arm (a result directory) for new targets")
    p.add_argument("outdir", help="the result directory of `modsynth design --out`")
    p.add_argument("--targets", required=True, help="JSON: a list shaped like task_locations, or "
                   '{"task_locations": [...], "obstacles": [...]}')
    p.add_argument("--obstacles", help="JSON: a list shaped like the spec's obstacles (default: the design's)")
    r = sub.add_parser("remap", help="map a designed arm (a result directory) to another module catalog")
    r.add_argument("outdir", help="the result directory of `modsynth design --out`")
    r.add_argument("--catalog", required=True, help="JSON: the catalog, merged over the default (null removes)")
    for q, default in ((p, "plan"), (r, "remap")):
        q.add_argument("--spec", help="the design's task spec (default OUTDIR/spec.json)")
        q.add_argument("--out", help=f"output directory (default OUTDIR/{default})")
        q.add_argument("--quiet", action="store_true", help="no progress on stderr")
    p.set_defaults(func=cmd_plan)
    r.set_defaults(func=cmd_remap)
