"""modsynth import-cobra: a CoBRA task file converted to a task spec (engine.importers.cobra).

    modsynth import-cobra TASK.json [--assets DIR] [--options OPTIONS.json] --out SPEC.json

Mesh files the task names are looked up under --assets DIR (the path as given, then
its file name), then relative to the task file's folder and its parent.  OPTIONS.json
is a partial task spec of design settings (dof_candidates, bounds, link_width,
time_limit_s, ...) added to the converted task.  Exit codes: 0 written (the spec is
validated), 2 invalid input or an unsupported task element (the message names it).
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from pydantic import ValidationError

from modsynth.engine.spec import TaskSpec, format_validation_error
from modsynth.worker.cli_input import InputError, read_json
from modsynth.engine.importers.mesh_files import MeshFileError, file_reader


def cobra_reader(task_path: Path, assets: Path | None):
    """read(name, field) of the task's mesh files (see the module doc for the order)."""
    roots = [assets] if assets is not None else []
    folder = task_path.absolute().parent
    by_path = file_reader(*roots, folder, folder.parent)
    by_name = file_reader(*roots)

    def read(name: str, field: str) -> bytes:
        try:
            return by_path(name, field)
        except MeshFileError:
            if assets is None:
                raise
            return by_name(Path(name).name, field)
    return read


def cmd_import_cobra(args: argparse.Namespace) -> int:
    # imported here, not with the command line: every other command would pay for it
    from modsynth.engine.importers.cobra import FREE_BASE_NOTE, CobraError, convert_task, free_base, with_options

    task_path = Path(args.task)
    task = read_json(args.task, "CoBRA task")
    options = read_json(args.options, "options") if args.options else None
    try:
        raw = with_options(convert_task(task, cobra_reader(task_path, Path(args.assets) if args.assets else None)),
                           options)
    except CobraError as e:
        raise InputError(f"{args.task}: {e}")
    # a task without goals (CoBRA's Empty) converts to a spec without task locations or paths:
    # written as it is, everything else validated, and `modsynth design` refuses it
    empty = not raw["task_locations"] and not raw.get("paths")
    probe = {**raw, "task_locations": [{"position": [0.0, 0.0, 0.0]}]} if empty else raw
    try:
        spec = TaskSpec.model_validate(probe)
    except ValidationError as e:
        raise InputError(f"{args.task}: the converted task is not a valid task spec:\n{format_validation_error(e)}")
    doc = spec.model_dump(mode="json")
    if empty:
        doc["task_locations"] = []
    out = Path(args.out)
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
        out.write_text(json.dumps(doc, indent=1))
    except OSError as e:
        raise InputError(f"--out {out}: cannot be written: {e}")
    dwell = sum(t["dwell_s"] for t in doc["task_locations"])
    print(f"imported {args.task}: {len(doc['task_locations'])} task locations, "
          + "".join(f"a path of {len(p['poses'])} poses, " for p in doc.get("paths", []))
          + f"{len(doc['obstacles'])} obstacles"
          + (f", {dwell:g} s of pauses" if dwell else "") + f" -> {out}", file=sys.stderr)
    if empty:
        print("warning: the task has no reach, at or follow goals, so the spec has no task locations and no "
              "paths; modsynth design needs at least one", file=sys.stderr)
    elif free_base(task):
        print(f"warning: {FREE_BASE_NOTE.format(region=doc['base_region'])}", file=sys.stderr)
    return 0


def add_cobra_command(sub) -> None:
    c = sub.add_parser("import-cobra", help="convert a CoBRA task file to a task spec",
                       description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    c.add_argument("task", metavar="TASK", help="CoBRA task JSON file")
    c.add_argument("--assets", metavar="DIR", help="folder of the mesh files the task names")
    c.add_argument("--options", metavar="OPTIONS", help="JSON partial task spec of design settings to add")
    c.add_argument("--out", required=True, metavar="SPEC", help="task spec JSON file to write")
    c.set_defaults(func=cmd_import_cobra)
