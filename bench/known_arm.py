"""Success rate of the engine on tasks made from known arms.

For each seed: sample an n-DoF arm, take its full tool poses at N configurations as
the TSLs, add boxes that clear it (tests/known_arm.py), run the full synthesis over
dof_candidates [2..8] and count the runs that return exactly dof = n.

Usage: python bench/known_arm.py [--seeds 10]
"""
from __future__ import annotations

import argparse
import os
import sys
import time

sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))

from tests.known_arm import known_arm_task  # noqa: E402
from modsynth.engine.synthesis.search import synthesize  # noqa: E402
from modsynth.engine.task import prepare_task


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, default=10)
    args = ap.parse_args()
    for n, N in ((3, 3), (4, 5)):
        hits, dofs, t0 = 0, [], time.perf_counter()
        for seed in range(args.seeds):
            spec = known_arm_task(n, N, seed)[0]
            r = synthesize(prepare_task(spec))
            dofs.append(r.dof)
            hits += r.dof == n
        dt = time.perf_counter() - t0
        print(f"{n}-DoF arm, {N} full poses: dof = {n} in {hits}/{args.seeds} seeds "
              f"(found {dofs}), {dt / args.seeds:.1f} s per task", flush=True)


if __name__ == "__main__":
    main()
