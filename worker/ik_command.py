"""modsynth ik: joint values for new targets of a designed arm, from its URDF.

    modsynth ik robot.urdf --position X Y Z [--rpy R P Y]
    modsynth ik robot.urdf --targets targets.json

Targets are in the frame of --base-link (default the URDF's root, world or <prefix>world:
the frame of the task spec) and reach --tip-link (default tool, or <prefix>tool); targets.json is a list shaped like the spec's
task_locations ({position, orientation_rpy (null: position only), position_tolerance,
orientation_tolerance, position_intervals, tool_axis}).  The tolerances default to the
task spec's (0.01 m, 0.0175 rad); a target's own tolerances override them, as in
task_locations.  The answer is JSON on stdout (errors: the distance from the target [m],
the rotation geodesic or, with tool_axis, the tool axis tilt [rad]):

    {"joint_names": [...], "solutions": [{"ok", "q", "position_error", "orientation_error",
                                          "message", "seconds"}]}

Exit codes: 0 every target solved, 1 some target not solved (its best iterate is given,
"ok" false), 2 invalid input, 130 interrupted.  The solver is engine.motion.ik.solve_ik (joint
limits of the URDF, restarts within the time budget); it checks kinematics only, not
collisions.
"""
from __future__ import annotations

import argparse
import json
import sys
import xml.etree.ElementTree as ET
from pathlib import Path
from typing import Optional

import numpy as np
from pydantic import TypeAdapter, ValidationError

from modsynth.engine.spec import TaskLocation, TaskSpec, format_validation_error
from modsynth.worker.cli_input import InputError, read_json

_TARGETS = TypeAdapter(list[TaskLocation])
#: the task spec's default tolerances: a target the design met is met here too
POSITION_TOLERANCE = TaskSpec.model_fields["position_tolerance"].default
ORIENTATION_TOLERANCE = TaskSpec.model_fields["orientation_tolerance"].default

_DESCRIPTION = "\n\n".join(part.split("The answer")[0].strip() for part in __doc__.split("\n\n")[::2][:2])
EPILOG = f"""\
output (stdout, JSON):
  {{"joint_names": [...], "solutions": [{{"ok", "q" [rad], "position_error" [m],
   "orientation_error" [rad], "message", "seconds"}}, one per target]}}
  progress: one "[ik] target k/N: ..." line per target on stderr.
exit codes:
  0  every target solved within its tolerances
  1  some target not solved (its best iterate is given, "ok" false)
  2  invalid input (the message names the option or the target's field)
  130 interrupted (Ctrl-C)
"""


def add_ik_command(sub) -> None:
    """Register ``modsynth ik`` on an argparse subparsers object."""
    p = sub.add_parser("ik", help="joint values for new targets of a designed arm (URDF)",
                       description=_DESCRIPTION,
                       epilog=EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("urdf", help="the arm's URDF (e.g. robot.urdf of a design)")
    goal = p.add_mutually_exclusive_group(required=True)
    goal.add_argument("--position", nargs=3, type=float, metavar=("X", "Y", "Z"), help="target position [m]")
    goal.add_argument("--targets", help="JSON file: a list of targets shaped like task_locations")
    p.add_argument("--rpy", nargs=3, type=float, metavar=("R", "P", "Y"),
                   help="target orientation, URDF rpy [rad] (with --position; omit for position only)")
    p.add_argument("--base-link", help="frame of the targets (default the URDF's root link: world, or "
                                       "<prefix>world for a design with a name prefix)")
    p.add_argument("--tip-link", help="the link that must reach them (default tool, or <prefix>tool)")
    p.add_argument("--seed-q", nargs="+", type=float, help="first seed [rad] per joint (default mid-limits)")
    p.add_argument("--budget", type=float, default=0.05, help="time budget per target [s] (default 0.05)")
    p.add_argument("--position-tolerance", type=float, default=POSITION_TOLERANCE,
                   help=f"[m] for targets without their own (default {POSITION_TOLERANCE}, the task spec's)")
    p.add_argument("--orientation-tolerance", type=float, default=ORIENTATION_TOLERANCE,
                   help=f"rotation geodesic [rad] for targets without their own (default {ORIENTATION_TOLERANCE}, "
                        "the task spec's)")
    p.add_argument("--random-seed", type=int, default=0, help="seed of the restarts (default 0)")
    p.set_defaults(func=cmd_ik)


def read_targets(args: argparse.Namespace) -> list[TaskLocation]:
    """The targets of the command line, validated; InputError names the field."""
    if args.targets is None:
        raw = [{"position": args.position, "orientation_rpy": args.rpy}]
        where = "--position/--rpy"
    else:
        where = args.targets
        raw = read_json(args.targets, "targets")
    try:
        targets = _TARGETS.validate_python(raw)
    except ValidationError as e:
        raise InputError(f"{where}: invalid target:\n{format_validation_error(e)}")
    if not targets:
        raise InputError(f"{where}: no targets")
    return targets


def default_links(urdf: str, base: Optional[str], tip: Optional[str]) -> tuple[str, str]:
    """(base, tip) with the defaults filled in: the URDF's root link, and its link ``tool`` or
    the one ``<prefix>tool`` (a design's names may carry a prefix, engine/export/names.py)."""
    root = ET.fromstring(urdf)
    links = [e.get("name") for e in root.iter("link")]
    if base is None:
        children = {j.find("child").get("link") for j in root.iter("joint") if j.find("child") is not None}
        base = next((n for n in links if n not in children), "world")
    if tip is None:
        tip = "tool" if "tool" in links else next((n for n in links if n.endswith("tool")), "tool")
    return base, tip


def reach_note(chain, position, pos_tol: float) -> str:
    """Why a target was missed, in ``modsynth plan``'s words where the arm cannot reach it:
    the target's distance from the first joint's origin against the sum of the chain's
    joint-to-joint offsets (an upper bound of the reach, :func:`engine.replan.reach`)."""
    from modsynth.engine.replan import unreachable_reason

    origin = (chain.base @ chain.fixed[0])[:3, 3]
    arm_reach = float(np.linalg.norm(chain.fixed[1:, :3, 3], axis=1).sum())
    distance = float(np.linalg.norm(np.asarray(position, dtype=float) - origin))
    if distance > arm_reach + pos_tol:
        return unreachable_reason(distance, arm_reach, {}, pos_tol, None, 0.0)
    return f"within the arm's reach ({distance:.3f} m of at most {arm_reach:.3f} m): no solution within the tolerances"


def cmd_ik(args: argparse.Namespace) -> int:
    from modsynth.engine.motion.chain import Chain
    from modsynth.engine.motion.ik import solve_ik
    from modsynth.engine.tolerance import tolerances_for

    for name in ("budget", "position_tolerance", "orientation_tolerance"):
        if not (getattr(args, name) > 0 and np.isfinite(getattr(args, name))):
            raise InputError(f"--{name.replace('_', '-')}: must be > 0, got {getattr(args, name)}")
    if args.rpy is not None and args.position is None:
        raise InputError("--rpy: only with --position")
    targets = read_targets(args)
    if not Path(args.urdf).is_file():
        raise InputError(f"urdf file not found: {args.urdf}")
    try:
        args.base_link, args.tip_link = default_links(Path(args.urdf).read_text(), args.base_link, args.tip_link)
        chain = Chain.from_urdf(args.urdf, args.base_link, args.tip_link)
    except (ValueError, KeyError) as e:
        raise InputError(f"{args.urdf}: {e}")
    except Exception as e:  # yourdfpy/lxml parse errors
        raise InputError(f"{args.urdf}: not a loadable URDF: {e}")
    if chain.n == 0:
        raise InputError(f"--tip-link {args.tip_link}: no revolute joint between {args.base_link!r} and it")
    seed = None if args.seed_q is None else np.asarray(args.seed_q, dtype=float)
    if seed is not None and seed.shape != (chain.n,):
        raise InputError(f"--seed-q: {chain.n} values expected (one per joint), got {len(seed)}")
    if seed is not None and not np.isfinite(seed).all():
        raise InputError(f"--seed-q: values must be finite, got {args.seed_q}")
    rng = np.random.default_rng(args.random_seed)
    tol = tolerances_for(targets, args.position_tolerance, args.orientation_tolerance)
    solutions = []
    for k in range(len(targets)):
        res = solve_ik(chain, tol.position[k], seed_q=seed, tolerance=tol.at(k), aim=1.0,
                       time_budget_s=args.budget, rng=rng)
        ep, eo = tol.at(k).errors(chain.fk(res.q)[None])
        message = res.message
        if not res.success:
            tol_k = targets[k].position_tolerance or args.position_tolerance
            message = f"{message}; {reach_note(chain, targets[k].position, tol_k)}"
        solutions.append({"ok": res.success, "q": res.q.tolist(), "position_error": float(ep[0]),
                          "orientation_error": float(eo[0]), "message": message,
                          "seconds": res.seconds})
        print(f"[ik] target {k + 1}/{len(targets)}: {message}", file=sys.stderr, flush=True)
    print(json.dumps({"joint_names": list(chain.joint_names), "solutions": solutions}, indent=2))
    return 0 if all(s["ok"] for s in solutions) else 1
