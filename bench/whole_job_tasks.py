"""The tasks of bench/whole_job.py: the fixed ones (the paper case, CoBRA PTP_2 and
PTP_3), the three that must be refused (made from the paper case), and the witness tasks
of every family of tests/witness.py (``ALL_FAMILIES``), cached on disk.

A witness is deterministic in (family, seed), so the cache only saves the generation
time (the 6-joint families need minutes of compose_modules calls per witness); a cache
entry is keyed by the family's parameters and the text of tests/witness.py, so an
edited generator never reuses an old witness.
"""
from __future__ import annotations

import copy
import hashlib
import json
import math
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Optional

import numpy as np

from modsynth.engine.spec import TaskSpec
from tests.witness import ALL_FAMILIES

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = ROOT / "examples"


@dataclass
class Task:
    """One row's task: its spec (JSON), what it is, and what the bench expects of it.

    kind : "fixed" | "refuse" | a family name; witness : the witness's DoF (families),
    or the most joints allowed (fixed: today's DoF), None for refusals.
    gen : how the witness was made (tries, rejections, seconds), families only."""

    name: str
    kind: str
    spec: dict
    seed: Optional[int] = None
    witness: Optional[int] = None
    gen: dict = field(default_factory=dict)


def _example(name: str) -> dict:
    return json.loads((EXAMPLES / name).read_text())


def fixed_tasks() -> list[Task]:
    """The paper case (at most 2 DoF) and CoBRA PTP_2, PTP_3 (at most 4 and 3 DoF)."""
    return [Task("paper", "fixed", _example("paper_case.json"), witness=2),
            Task("PTP_2", "fixed", _example("cobra_PTP_2.json"), witness=4),
            Task("PTP_3", "fixed", _example("cobra_PTP_3.json"), witness=3)]


def bounds_reach(spec: dict) -> float:
    """An upper bound [m] on the distance from the base origin of any arm within the
    spec's bounds: each of the at most max(dof_candidates) links spans at most
    hypot(max |a|, max |d|)."""
    b = TaskSpec.model_validate(spec).bounds
    amax, dmax = max(abs(x) for x in b.a), max(abs(x) for x in b.d)
    return max(TaskSpec.model_validate(spec).dof_candidates) * math.hypot(amax, dmax)


HEAVY_DISTANCE = 5.0  # [m] of the too_heavy TSL (the "TSL 5 m away")


def joint1_moment_bound(spec: dict, r: float) -> tuple[float, float]:
    """(a lower bound [N m] on the gravity torque about joint 1, the strongest module's
    nominal torque [N m]) for any arm within the spec's bounds whose tool is at horizontal
    distance r [m] from joint 1's axis, perpendicular to that horizontal axis.

    The tool is the last DH frame's origin o_n; joint k sits on the axis through o_(k-1),
    and |o_n - o_(k-1)| <= span (n - k + 1) with span = hypot(max |a|, max |d|), so joint
    k's module is at least r - span (n - k + 1) out along the lever (every link point
    too, and none of them behind the axis when that is >= 0).  Only n = max(dof_candidates)
    can reach when r > span (n - 1).  The bound counts the modules (the lightest
    actuator with its casings where the lever is positive, the heaviest where it is
    negative), the tool flange and the payload at r; links only add."""
    cat = json.loads((ROOT / "engine" / "data" / "catalog.json").read_text())
    mass = {k: a["mass_kg"] + cat["casings"][k]["input_mass_kg"]["value"] + cat["casings"][k]["output_mass_kg"]["value"]
            for k, a in cat["actuators"].items()}
    n = max(spec["dof_candidates"])
    span = bounds_reach(spec) / n
    levers = [r - span * (n - k + 1) for k in range(2, n + 1)]  # joint 1's own module is on the axis
    moment = sum((min(mass.values()) if x >= 0 else max(mass.values())) * x for x in levers)
    moment += (spec.get("payload_kg", 0.0) + cat["tool_flange"]["mass_kg"]["value"]) * r
    return cat["gravity_m_s2"]["value"] * moment, max(a["nominal_torque_nm"] for a in cat["actuators"].values())


def refusal_tasks() -> list[Task]:
    """Three variants of the paper case that no arm can do (each replaces one TSL):

    inside_box : TSL 0 at the centre of obstacle 0 (a 0.1 m cube);
    beyond     : TSL 2 at 1.25 x :func:`bounds_reach` from the base (no arm within the
                 bounds reaches it);
    too_heavy  : the base turned by 90 deg about x (joint 1's axis horizontal, along -y)
                 and TSL 2 at HEAVY_DISTANCE (5 m, within :func:`bounds_reach`) along x:
                 any arm of the bounds that reaches it holds, at joint 1, at least
                 :func:`joint1_moment_bound` (about 95 N m), more than the strongest
                 module's 12 N m.  (With the base upright, an arm whose axes are all
                 vertical carries no gravity torque at any joint, so a far TSL alone
                 proves nothing about torque.)
    """
    paper = _example("paper_case.json")
    reach = bounds_reach(paper)
    assert HEAVY_DISTANCE < reach
    tau, nominal = joint1_moment_bound(paper, HEAVY_DISTANCE)
    assert tau > nominal
    out = []
    for name, k, pos in (("inside_box", 0, paper["obstacles"][0]["position"]),
                         ("beyond", 2, [1.25 * reach, 0.0, 0.5]),
                         ("too_heavy", 2, [HEAVY_DISTANCE, 0.0, 0.0])):
        spec = copy.deepcopy(paper)
        spec["name"] = f"refuse-{name}"
        spec["task_locations"][k] = {"position": [float(x) for x in pos]}
        if name == "too_heavy":
            spec["base_pose"]["rpy"] = [math.pi / 2, 0.0, 0.0]
            spec["description"] = (f"TSL {k} at {HEAVY_DISTANCE} m from the horizontal joint-1 axis: any arm of the "
                                   f"bounds that reaches it holds >= {tau:.1f} N m at joint 1 (nominal <= {nominal} N m)")
        out.append(Task(name, "refuse", spec))
    return out


def _cache_key(family: str, seed: int) -> str:
    text = (ROOT / "tests" / "witness.py").read_bytes()
    params = json.dumps(asdict(ALL_FAMILIES[family]), sort_keys=True).encode()
    return hashlib.sha256(text + params + str(seed).encode()).hexdigest()[:16]


def family_task(family: str, seed: int, cache: Optional[Path] = None) -> Task:
    """The witness task of ``family`` for ``seed`` (from ``cache`` when it holds it)."""
    path = cache / f"{family}_{seed}_{_cache_key(family, seed)}.json" if cache else None
    if path is not None and path.exists():
        d = json.loads(path.read_text())
        d["gen"]["cached"] = True
        return Task(f"{family}", family, d["spec"], seed, d["witness"], d["gen"])
    stats: dict = {}
    t0 = time.perf_counter()
    try:
        spec, dh, q = ALL_FAMILIES[family].task(seed, stats)
    except RuntimeError as e:  # no witness within max_tries: a row that says so
        stats.update(seconds=round(time.perf_counter() - t0, 1), error=str(e))
        return Task(family, family, {}, seed, ALL_FAMILIES[family].n, stats)
    stats["seconds"] = round(time.perf_counter() - t0, 1)
    task = Task(family, family, spec.model_dump(mode="json"), seed, int(len(dh)), stats)
    if path is not None:
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps({"spec": task.spec, "witness": task.witness, "gen": stats,
                                    "dh": np.asarray(dh).tolist(), "q": np.asarray(q).tolist()}))
    return task
