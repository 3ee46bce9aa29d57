"""Exports of a finished design for ROS 2 / MoveIt 2, for the CLI and the API.

    modsynth export OUTDIR [--out DIR] [--moveit DIR]
    modsynth design SPEC --out OUTDIR --moveit DIR

``export`` reads a result directory (``modsynth design --out``, or ``modsynth plan``'s
``--out``): it writes ``trajectories.json`` and ``trajectories.csv``
(:mod:`engine.export.trajectories`) from its ``paths.json`` into ``--out`` (default
OUTDIR), and with ``--moveit`` the MoveIt 2 package (:mod:`engine.export.moveit`) from
its ``spec.json``, ``robot.urdf`` and ``robot.srdf`` into ``DIR/<robot>_moveit_config/``
(the folder the API's ``moveit.zip`` holds).  :class:`DesignExports`
is what ``modsynth serve`` hands to the API for ``/designs/{id}/moveit.zip`` and
``/designs/{id}/trajectories`` (the service does not import the engine).
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any, Mapping, Optional

from modsynth.worker.cli_input import InputError, read_json

# the MoveIt export (yaml) and the trajectories are imported where used: `modsynth design`
# imports this module for --moveit, and most runs never export


class DesignExports:
    """The engine side of the export routes (:class:`service.app.Exporter`)."""

    def moveit_zip(self, spec: Mapping[str, Any], urdf: str, srdf: str, timestamp: Optional[float],
                   paths_json: Optional[str] = None) -> bytes:
        from modsynth.engine.export.moveit import package_zip

        return package_zip(spec, urdf, srdf, timestamp, paths_json)

    def trajectories(self, paths_json: str, fmt: str) -> str:
        from modsynth.engine.export.trajectories import trajectories_csv, trajectories_json

        return trajectories_csv(paths_json) if fmt == "csv" else trajectories_json(paths_json)


def write_package(out: Path, spec: Mapping[str, Any], urdf: str, srdf: str, paths_json: Optional[str] = None) -> Path:
    """Write the MoveIt package's files into ``out/<package name>/`` (created), as the zip
    holds them (with ``config/trajectories.json`` of ``paths_json``'s segments when given);
    returns that folder."""
    from modsynth.engine.export.moveit import package_files

    pkg, files = package_files(spec, urdf, srdf, paths_json=paths_json)
    try:
        for path, text in files.items():
            (out / pkg / path).parent.mkdir(parents=True, exist_ok=True)
            (out / pkg / path).write_text(text)
    except OSError as e:
        raise InputError(f"--moveit {out}: cannot write the package: {e}")
    return out / pkg


def _text(path: Path) -> str:
    try:
        return path.read_text()
    except OSError as e:
        raise InputError(f"{path}: cannot read: {e.strerror or e}")


def cmd_export(args: argparse.Namespace) -> int:
    from modsynth.engine.export.trajectories import trajectories_csv, trajectories_json

    src = Path(args.outdir)
    paths = _text(src / "paths.json")
    try:
        docs = {"trajectories.json": trajectories_json(paths), "trajectories.csv": trajectories_csv(paths)}
    except (ValueError, KeyError, TypeError) as e:
        raise InputError(f"{src / 'paths.json'}: not a modsynth paths.json: {e}")
    out = Path(args.out or src)
    try:
        out.mkdir(parents=True, exist_ok=True)
        for name, text in docs.items():
            (out / name).write_text(text)
    except OSError as e:
        raise InputError(f"--out {out}: cannot be used as the output directory: {e}")
    print(f"wrote {out / 'trajectories.json'} and trajectories.csv "
          f"({len(json.loads(docs['trajectories.json'])['segments'])} segments)", file=sys.stderr)
    if args.moveit:
        spec = read_json(str(src / "spec.json"), "spec")
        pkg = write_package(Path(args.moveit), spec, _text(src / "robot.urdf"), _text(src / "robot.srdf"), paths)
        print(f"wrote MoveIt package {pkg.name} -> {pkg}", file=sys.stderr)
    return 0


EXPORT_HELP = """\
Export a result directory (of `modsynth design --out DIR` or `modsynth plan --out DIR`):
  trajectories.json   every planned segment as a trajectory_msgs/JointTrajectory-shaped
                      document (joint_names; points with positions, velocities,
                      accelerations, time_from_start)
  trajectories.csv    the same points, one row each
from its paths.json, into --out (default: OUTDIR); with --moveit DIR, also a MoveIt 2
config package (the Setup Assistant's layout) from its spec.json, robot.urdf, robot.srdf,
in DIR/<robot>_moveit_config/ (as in the API's moveit.zip).
Exit codes: 0 written, 2 bad input (a missing or unreadable file, named)."""


def add_export_command(sub: argparse._SubParsersAction) -> None:
    """Register ``modsynth export`` on the CLI's subparsers."""
    e = sub.add_parser("export", help="trajectories (JointTrajectory JSON, CSV) and a MoveIt 2 package "
                                      "of a result directory",
                       description=EXPORT_HELP, formatter_class=argparse.RawDescriptionHelpFormatter)
    e.add_argument("outdir", help="a result directory (of `modsynth design --out` or `modsynth plan`)")
    e.add_argument("--out", help="where trajectories.json and trajectories.csv go (default OUTDIR)")
    e.add_argument("--moveit", metavar="DIR", help="also write the MoveIt 2 config package into "
                                                   "DIR/<robot>_moveit_config/ (needs OUTDIR's spec.json, "
                                                   "robot.urdf, robot.srdf)")
    e.set_defaults(func=cmd_export)
