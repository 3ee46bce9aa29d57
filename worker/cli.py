"""modsynth: design a modular robot arm for a task, and serve the design API.

Commands:
  design   SPEC.json --out DIR   design an arm; writes result.json, the URDF, SRDF, BOM,
                                 paths, spec.json, viewer.html and plots/ into DIR
  ik       URDF --position/--targets   joint values for new targets of a designed arm
  plan     OUTDIR --targets FILE   re-plan a designed arm (a result directory) for new targets
  remap    OUTDIR --catalog FILE   map a designed arm to another module catalog (a revision)
  export   OUTDIR   trajectories (JointTrajectory JSON, CSV) and, with --moveit, a MoveIt 2 package
  import-cobra TASK.json --out SPEC.json   convert a CoBRA task file to a task spec
  serve    the HTTP API and its workers (what `make run` starts)
  worker   one more queue worker on the same database
  openapi  write the OpenAPI document

Run `modsynth COMMAND --help` for a command's options, outputs and exit codes.
"""
from __future__ import annotations

import time

STARTED = time.monotonic()  # the process's start: time_limit_s counts from here for the command line's design

import argparse  # noqa: E402
import logging
import os
import shutil
import signal
import sys
import tempfile
from pathlib import Path
from typing import Callable, Optional

from pydantic import ValidationError

from modsynth.engine.spec import TaskSpec, format_validation_error
from modsynth.service import __version__
from modsynth.worker.cli_input import InputError, read_json
from modsynth.worker.exports import add_export_command, write_package
from modsynth.worker.cobra_command import add_cobra_command
from modsynth.worker.ik_command import add_ik_command
from modsynth.engine.importers.mesh_files import MeshFileError, file_reader, inline_mesh_files
from modsynth.worker.revise_command import add_revision_commands
from modsynth.worker.serve import add_service_commands

EXIT_OK, EXIT_INFEASIBLE, EXIT_INVALID, EXIT_INTERRUPTED, EXIT_TERMINATED = 0, 1, 2, 130, 143
VIEWS_RESERVE_S = 1.5  # [s] of time_limit_s kept for writing viewer.html and the plots (at most 5 %)
OUTPUTS = ("result.json", "robot.urdf", "robot.srdf", "bom.json", "bom.csv", "paths.json", "spec.json",
           "viewer.html")
PLOTS = ("joints", "torques", "clearance", "search", "candidates", "path_deviation")  # engine.export.plots.NAMES

DESIGN_EPILOG = f"""\
outputs (in DIR, written only when the run ends; an earlier DIR's files of the same
names are replaced):
  {", ".join(OUTPUTS)},
  plots/{{{",".join(PLOTS)}}}.png
  result.json (the design, or why none does the task), spec.json (the validated spec, for
  `modsynth plan/remap DIR`), viewer.html (a 3-D page of the design, one file: open it in a
  browser) and the plots it has are always written; robot.urdf, robot.srdf, bom.json,
  bom.csv and paths.json once a design was built; with --moveit, the MoveIt 2 package in
  <the --moveit folder>/<robot>_moveit_config/.
progress:
  one line per report on stderr, e.g. "[search     42.0%] dof 3: start 5/64"; then a
  summary line ("succeeded: dof 2, units L3-L4 -> DIR/result.json").  A warning when every
  angle of the spec is a whole number and one is past pi: degrees? (angles are radians)
exit codes:
  0  a design that does the task (status succeeded)
  1  no design does the task (status infeasible; result.json says why)
  2  invalid input (the message names the field, e.g. bounds.d)
  130 interrupted (Ctrl-C), 143 terminated (SIGTERM): nothing is written, DIR is left as it
     was, and no staging folder stays behind
"""


def load_spec(path: str) -> TaskSpec:
    """Read and validate a task spec; raise InputError naming the field."""
    raw = read_json(path, "spec")
    try:  # mesh obstacles given as files (STL, OBJ, PLY) are relative to the spec
        raw = inline_mesh_files(raw, file_reader(Path(path).absolute().parent))
    except MeshFileError as e:
        raise InputError(f"{path}: invalid task spec:\n{e}")
    try:
        return TaskSpec.model_validate(raw)
    except ValidationError as e:
        raise InputError(f"{path}: invalid task spec:\n{format_validation_error(e)}")


def with_prefix(spec: TaskSpec, prefix: Optional[str]) -> TaskSpec:
    """``spec`` with ``name_prefix`` = ``prefix`` (``--prefix``) when given, validated."""
    if prefix is None:
        return spec
    try:
        return TaskSpec.model_validate({**spec.model_dump(mode="json"), "name_prefix": prefix})
    except ValidationError as e:
        raise InputError(f"--prefix {prefix!r}: {format_validation_error(e)}")


def _stderr_progress(stage: str, frac: float, msg: str) -> None:
    print(f"[{stage:9s} {100 * frac:5.1f}%] {msg}", file=sys.stderr, flush=True)


def _staging_dir(out: Path) -> Path:
    """A hidden directory beside ``out`` that the run writes into (InputError if ``out``
    cannot be the output directory); its files move into ``out`` only at the end."""
    if out.exists() and not out.is_dir():
        raise InputError(f"--out {out}: cannot be used as the output directory: it is a file")
    try:
        out.absolute().parent.mkdir(parents=True, exist_ok=True)
        return Path(tempfile.mkdtemp(prefix=f".{out.name or 'out'}.", suffix=".partial",
                                     dir=out.absolute().parent))
    except OSError as e:
        raise InputError(f"--out {out}: cannot be used as the output directory: {e}")


def cmd_design(args: argparse.Namespace) -> int:
    from modsynth.worker.outcome import summary
    from modsynth.engine.pipeline import run_design
    from modsynth.engine.task import prepare_task
    from modsynth.engine.export.viewer import design_files, write_files
    from modsynth.engine.spec_warnings import degrees_warning

    spec = with_prefix(load_spec(args.spec), args.prefix)
    warning = degrees_warning(spec)
    if warning:
        print(f"warning: {warning}", file=sys.stderr)
    out = Path(args.out)
    staging = _staging_dir(out)
    try:
        task = prepare_task(spec)  # the pipeline's, and the views'
        res = run_design(spec, progress=None if args.quiet else _stderr_progress, task=task, started=args.started,
                         reserve_s=min(VIEWS_RESERVE_S, 0.05 * spec.time_limit_s))
        if not args.quiet:
            _stderr_progress("views", 0.0, "writing viewer.html and plots/")
        written = write_files(staging, design_files(spec, res.result, res.artifacts, task))
        out.mkdir(parents=True, exist_ok=True)
        for name in written:
            (out / name).parent.mkdir(parents=True, exist_ok=True)
            os.replace(staging / name, out / name)
    finally:
        shutil.rmtree(staging, ignore_errors=True)
    print(f"{summary(res.result)} -> {out / 'result.json'}", file=sys.stderr)
    if args.moveit and "robot.urdf" in res.artifacts:
        pkg = write_package(Path(args.moveit), spec.model_dump(mode="json"),
                            res.artifacts["robot.urdf"], res.artifacts["robot.srdf"], res.artifacts.get("paths.json"))
        print(f"MoveIt package {pkg.name} -> {pkg}", file=sys.stderr)
    elif args.moveit:
        print(f"no MoveIt package: the design has no URDF ({res.result['status']})", file=sys.stderr)
    return EXIT_OK if res.result["status"] == "succeeded" else EXIT_INFEASIBLE


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="modsynth", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--version", action="version", version=f"modsynth {__version__}",
                   help="print the version and exit")
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND")
    d = sub.add_parser("design", help="design an arm for a task spec",
                       description="Design the arm with the fewest joints that does the task in SPEC.",
                       epilog=DESIGN_EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    d.add_argument("spec", metavar="SPEC", help="task spec JSON file (the body of POST /designs)")
    d.add_argument("--out", required=True, metavar="DIR", help="output directory (created if missing)")
    d.add_argument("--quiet", action="store_true", help="no progress lines on stderr")
    d.add_argument("--moveit", metavar="DIR", help="also write a MoveIt 2 config package of the arm into "
                                                   "DIR/<robot>_moveit_config/ (see `modsynth export --help`)")
    d.add_argument("--prefix", nargs="?", const="auto", metavar="PREFIX",
                   help="put PREFIX before every joint and link name (URDF, SRDF, paths, MoveIt package), so "
                        "that two arms can share a ROS scene; --prefix alone: the design's name plus '_' "
                        "(the spec's name_prefix; overrides it)")
    d.set_defaults(func=cmd_design)
    add_ik_command(sub)
    add_export_command(sub)
    add_cobra_command(sub)
    add_revision_commands(sub)
    add_service_commands(sub)
    return p


class Terminated(BaseException):
    """SIGTERM, raised in the main thread so that the staging folder is removed on the way out."""


def _terminate(signum, frame) -> None:
    raise Terminated()


def _exit_now(code: int) -> None:
    """End a ``modsynth design`` process once its files are written and closed: flush the
    streams and the logging handlers and skip the interpreter's teardown of its modules
    (numpy, scipy, FCL, pinocchio, matplotlib and the engine: about 0.45 s on a quiet
    2-core machine, a tenth of the paper case).  Nothing is left to run at exit: the
    worker pools are shut down and the staging folder is removed before this."""
    logging.shutdown()
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (OSError, ValueError):  # a closed or broken pipe: nothing more can be said
            pass
    os._exit(code)


def main(argv: Optional[list[str]] = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)  # argparse exits 2 on bad usage
    # the command line's design counts time_limit_s from the process start; main() called
    # in-process (tests, scripts) from its call
    args.started = STARTED if argv is None else time.monotonic()
    if args.command == "design":  # serve and worker have their own SIGTERM handling
        signal.signal(signal.SIGTERM, _terminate)
    func: Callable[[argparse.Namespace], int] = args.func
    try:
        code = func(args)
        if argv is None and args.command == "design":
            _exit_now(code)
        return code
    except InputError as e:
        print(f"error: {e}", file=sys.stderr)
        return EXIT_INVALID
    except KeyboardInterrupt:
        print(f"interrupted: modsynth {args.command} stopped, nothing written", file=sys.stderr)
        return EXIT_INTERRUPTED
    except Terminated:
        print(f"terminated: modsynth {args.command} stopped, nothing written", file=sys.stderr)
        return EXIT_TERMINATED


if __name__ == "__main__":
    sys.exit(main())
