"""How often a base region lowers the DoF against the base fixed at the region's centre.

Per seed: a region (a 0.4 m x 0.4 m box on the floor, any yaw) and 2 to 4 TSLs 0.45 to
0.85 m from its centre, each position-only or with a full orientation (0.1 rad), and a box
obstacle beside them; bounds a, d in [0, 0.15] m, DoF candidates 2..6.  The same task is
designed twice through ``modsynth design`` (a process each, as a user runs it): with the
base at the centre, and with ``base_region``.  Prints per seed the DoF (or "-" when
infeasible) and seconds of both, then how often the region lowered, kept or raised the DoF
and how often it made an infeasible task feasible.

    python bench/base_region.py [--seeds 10]
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
HALF = 0.2  # [m] the region's half-width in x and y


def task(seed: int) -> dict:
    """The centre-based spec of ``seed`` (its ``base_region`` is added by the caller)."""
    rng = np.random.default_rng(seed)
    tsls = []
    for _ in range(int(rng.integers(2, 5))):
        r, phi, z = rng.uniform(0.45, 0.85), rng.uniform(-0.6, 0.6), rng.uniform(0.05, 0.35)
        t = {"position": [float(r * np.cos(phi)), float(r * np.sin(phi)), float(z)]}
        if rng.random() < 0.5:
            t |= {"orientation_rpy": [float(np.pi), 0.0, float(rng.uniform(-np.pi, np.pi))],
                  "orientation_tolerance": 0.1}
        tsls.append(t)
    far = max(tsls, key=lambda t: t["position"][0])["position"]
    post = {"type": "box", "name": "post", "position": [far[0] - 0.15, far[1] + 0.25, 0.2], "size": [0.08, 0.08, 0.4]}
    return {"name": f"base-region-{seed}", "seed": seed, "base_pose": {"position": [0.0, 0.0, 0.0]},
            "bounds": {"a": [0.0, 0.15], "d": [0.0, 0.15]}, "dof_candidates": [2, 3, 4, 5, 6],
            "task_locations": tsls, "obstacles": [post], "time_limit_s": 120.0}


def design(spec: dict, tmp: Path, name: str) -> tuple[int | None, float, str]:
    """(DoF or None, seconds, status) of ``modsynth design`` on spec."""
    path, out = tmp / f"{name}.json", tmp / name
    path.write_text(json.dumps(spec))
    t0 = time.monotonic()
    subprocess.run([sys.executable, "-m", "modsynth.worker.cli", "design", str(path), "--out", str(out), "--quiet"],
                   cwd=ROOT, env=dict(os.environ, PYTHONPATH=str(ROOT)), capture_output=True)
    r = json.loads((out / "result.json").read_text())
    return (r["dof"] if r["status"] == "succeeded" else None), time.monotonic() - t0, r["status"]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--seeds", type=int, default=10)
    args = ap.parse_args()
    region = {"x": [-HALF, HALF], "y": [-HALF, HALF], "yaw": [-np.pi, np.pi]}
    tally = {"lower": 0, "same": 0, "higher": 0, "made feasible": 0, "both infeasible": 0, "lost": 0}
    print(f"{'seed':>4s} {'TSLs':>4s} {'centre dof':>10s} {'s':>6s} {'region dof':>10s} {'s':>6s}")
    for seed in range(args.seeds):
        spec = task(seed)
        with tempfile.TemporaryDirectory() as tmp:
            c, cs, _ = design(spec, Path(tmp), "centre")
            r, rs, _ = design({**spec, "base_region": region}, Path(tmp), "region")
        key = ("both infeasible" if c is None and r is None else "made feasible" if c is None else
               "lost" if r is None else "lower" if r < c else "same" if r == c else "higher")
        tally[key] += 1
        print(f"{seed:>4d} {len(spec['task_locations']):>4d} {c if c else '-':>10} {cs:>6.1f} "
              f"{r if r else '-':>10} {rs:>6.1f}  {key}")
    print("; ".join(f"{k}: {v}" for k, v in tally.items()) + f" (of {args.seeds} tasks)")


if __name__ == "__main__":
    main()
