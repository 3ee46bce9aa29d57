"""The ``modsynth`` command line.

``modsynth design SPEC.json --out DIR`` runs the pipeline and writes ``DIR/result.json``
(plus the artifacts of the later stages).  Exit codes: 0 feasible, 1 infeasible,
2 invalid input (the message names the field).  ``modsynth ik`` (:mod:`worker.ik_command`)
solves new targets of a designed arm; ``serve``/``worker``/``openapi`` run the service.
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Callable, Optional

from pydantic import ValidationError

from service.spec import TaskSpec, format_validation_error
from worker.cli_input import InputError, read_json
from worker.ik_command import add_ik_command
from worker.serve import add_service_commands

EXIT_OK, EXIT_INFEASIBLE, EXIT_INVALID = 0, 1, 2


def load_spec(path: str) -> TaskSpec:
    """Read and validate a task spec; raise InputError naming the field."""
    raw = read_json(path, "spec")
    try:
        return TaskSpec.model_validate(raw)
    except ValidationError as e:
        raise InputError(f"{path}: invalid task spec:\n{format_validation_error(e)}")


def _stderr_progress(stage: str, frac: float, msg: str) -> None:
    print(f"[{stage:9s} {100 * frac:5.1f}%] {msg}", file=sys.stderr, flush=True)


def cmd_design(args: argparse.Namespace) -> int:
    from worker.pipeline import run_design
    from worker.viewer import write_design_views

    spec = load_spec(args.spec)
    out = Path(args.out)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise InputError(f"--out {args.out}: cannot be used as the output directory: {e}")
    progress = None if args.quiet else _stderr_progress
    res = run_design(spec, progress=progress)
    (out / "result.json").write_text(json.dumps(res.result, indent=2))
    for name, text in res.artifacts.items():
        (out / name).write_text(text)
    if progress is not None:
        progress("views", 0.0, "writing viewer.html and plots/")
    write_design_views(out, spec, res.result, res.artifacts)
    status = res.result["status"]
    print(f"{status}: dof={res.result.get('dof')} -> {out / 'result.json'}", file=sys.stderr)
    if status != "succeeded":
        print(f"reason: {res.result.get('reason')}", file=sys.stderr)
    return EXIT_OK if status == "succeeded" else EXIT_INFEASIBLE


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="modsynth", description=__doc__.splitlines()[0])
    sub = p.add_subparsers(dest="command", required=True)
    d = sub.add_parser("design", help="design an arm for a task spec")
    d.add_argument("spec", help="task spec JSON file")
    d.add_argument("--out", required=True, help="output directory")
    d.add_argument("--quiet", action="store_true", help="no progress on stderr")
    d.set_defaults(func=cmd_design)
    add_ik_command(sub)
    add_service_commands(sub)
    return p


def main(argv: Optional[list[str]] = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)  # argparse exits 2 on bad usage
    func: Callable[[argparse.Namespace], int] = args.func
    try:
        return func(args)
    except InputError as e:
        print(f"error: {e}", file=sys.stderr)
        return EXIT_INVALID


if __name__ == "__main__":
    sys.exit(main())
