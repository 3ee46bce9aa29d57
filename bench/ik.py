"""modsynth IK beside TRAC-IK (pytracik) on generated URDFs of a 6-DoF and a 4-DoF design.

For each design: 1,000 random reachable full-pose targets (FK of joint values drawn
uniformly in the limits, seeded), both solvers seeded with the same joint values
(mid-limits), both answers verified by an independent FK (yourdfpy on the same URDF).
Prints the solve rate and the median time of each, at two budgets (TRAC-IK's default
5 ms and modsynth's default 50 ms): TRAC-IK through its Python wrapper (``trac_ik.TracIK``),
modsynth's ``solve_ik`` as the callers use it (full pose: TRAC-IK on the chain, see
engine/motion/ik.py) and modsynth's own numpy solvers (``strategies=("dls", "sqp")``, which
serve position-only targets), with the time ratio and solve-rate difference against
TRAC-IK at the same budget, and the acceptance check (at the first budget: rate >=
TRAC-IK's and median time <= 1.2x TRAC-IK's).

The URDF is the project's own export (engine/export/urdf.py): each DH table is mapped
to catalog modules (lengths and twists snapped), given bodies, and written as the
as-built URDF (world -> base_link -> joint_1 .. joint_n -> tool); both solvers work on
the chain base_link -> tool of that file.

Run: python bench/ik.py [--targets 1000] [--budget 0.005]
"""
from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import yourdfpy  # noqa: E402
from trac_ik import TracIK  # noqa: E402

from modsynth.engine.modules.catalog import load_catalog  # noqa: E402
from modsynth.engine.motion.chain import Chain  # noqa: E402
from modsynth.engine.motion.ik import STRATEGIES, solve_ik  # noqa: E402
from modsynth.engine.modules.mass_model import build_bodies  # noqa: E402
from modsynth.engine.modules.mapping import map_dh  # noqa: E402
from modsynth.engine.export.urdf import urdf_xml  # noqa: E402

DESIGNS = {
    "6-DoF": np.array([[0.0, np.pi / 2, 0.3], [0.35, 0.0, 0.0], [0.05, np.pi / 2, 0.0],
                       [0.0, -np.pi / 2, 0.3], [0.0, np.pi / 2, 0.0], [0.0, 0.0, 0.1]]),
    "4-DoF": np.array([[0.0, np.pi / 2, 0.3], [0.3, 0.0, 0.0], [0.25, np.pi / 2, 0.0], [0.0, 0.0, 0.1]]),
}
POS_TOL, ROT_TOL = 1e-5, 1e-5  # [m], [rad]: the answer check for both solvers


def design_urdf(dh: np.ndarray, variants: str) -> str:
    """The exported URDF of the modular arm for DH table ``dh`` (n, 3), units ``variants``."""
    cat = load_catalog()
    mapping = map_dh(dh, cat)
    bodies = build_bodies(mapping, variants, cat, 0.04, 0.5)
    return urdf_xml("bench_arm", mapping.dh, variants, bodies, cat, np.eye(4), (-np.pi, np.pi))


def _rot_err(Ra, Rb) -> float:
    return float(np.arccos(np.clip((np.trace(Ra.T @ Rb) - 1.0) / 2.0, -1.0, 1.0)))


def run_design(name: str, dh: np.ndarray, targets: int, budget: float, mine_budget: float) -> None:
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "arm.urdf"
        path.write_text(design_urdf(dh, "H" * (len(dh) // 2) + "L" * (len(dh) - len(dh) // 2)))
        robot = yourdfpy.URDF.load(str(path))
        chain = Chain.from_urdf(str(path), "base_link", "tool")
        trac = {b: TracIK("base_link", "tool", str(path), timeout=b, epsilon=1e-5, solver_type="Speed")
                for b in (budget, mine_budget)}
    n = chain.n
    rng = np.random.default_rng(12345)

    def fk(q):  # independent FK: yourdfpy on the same URDF
        robot.update_cfg(dict(zip(chain.joint_names, q)))
        return robot.get_transform("tool", "base_link")

    Qt = rng.uniform(chain.lower, chain.upper, (targets, n))
    poses = [fk(q) for q in Qt]
    seed = 0.5 * (chain.lower + chain.upper)

    def verified(q, T) -> bool:
        if q is None:
            return False
        Ts = fk(np.asarray(q))
        in_lim = np.all(q >= chain.lower - 1e-9) and np.all(q <= chain.upper + 1e-9)
        return bool(in_lim and np.linalg.norm(Ts[:3, 3] - T[:3, 3]) <= POS_TOL * np.sqrt(3)
                    and _rot_err(Ts[:3, :3], T[:3, :3]) <= ROT_TOL * np.sqrt(3))

    solvers = []  # each budget: TRAC-IK, then modsynth (as called, and its own solvers) with the same budget
    for b in (budget, mine_budget):
        solvers.append((f"TRAC-IK ({b * 1e3:g} ms)", lambda T, t=trac[b]: t.ik(T[:3, 3], T[:3, :3], seed)))
        for tag, strat in (("modsynth", None), ("modsynth own", STRATEGIES)):
            solvers.append((f"{tag} ({b * 1e3:g} ms)", lambda T, b=b, r=np.random.default_rng(7), s=strat:
                            _mine(chain, T, seed, b, r, s)))
    times, ok = np.zeros((len(solvers), targets)), np.zeros(len(solvers))
    for k, T in enumerate(poses):  # interleaved, so a change of machine load hits every solver alike
        for j, (label, solve) in enumerate(solvers):
            t0 = time.perf_counter()
            q = solve(T)
            times[j, k] = time.perf_counter() - t0
            ok[j] += verified(q, T)
    rows = [(label, ok[j] / targets, float(np.median(times[j]))) for j, (label, _) in enumerate(solvers)]
    print(f"\n{name}: {targets} random reachable full-pose targets, seed = mid-limits, "
          f"answers verified by yourdfpy FK (<= {POS_TOL * np.sqrt(3):.2g} m, {ROT_TOL * np.sqrt(3):.2g} rad)")
    print(f"  {'solver':22s} {'solve rate':>10s} {'median time':>12s} {'time ratio':>11s} {'rate - TRAC-IK':>15s}")
    for k, (label, rate, med) in enumerate(rows):  # ratios against TRAC-IK at the same budget
        ref = rows[k - k % 3]
        print(f"  {label:22s} {100 * rate:9.1f}% {med * 1e3:10.3f} ms {med / ref[2]:10.2f}x "
              f"{100 * (rate - ref[1]):+14.1f}%")
    (_, r_rate, r_med), (_, m_rate, m_med) = rows[0], rows[1]
    met = m_rate >= r_rate and m_med <= 1.2 * r_med
    print(f"  acceptance at {budget * 1e3:g} ms: rate {100 * m_rate:.1f}% >= {100 * r_rate:.1f}% and median "
          f"{m_med * 1e3:.3f} ms <= 1.2 x {r_med * 1e3:.3f} ms: {'met' if met else 'NOT met'}")


def _mine(chain: Chain, T: np.ndarray, seed: np.ndarray, budget: float, rng, strategies) -> np.ndarray | None:
    # solve_ik's tolerances are norms: the verification's (TRAC-IK's epsilon per component)
    res = solve_ik(chain, T[:3, 3], T[:3, :3], seed_q=seed, position_tolerance=POS_TOL * np.sqrt(3),
                   orientation_tolerance=ROT_TOL * np.sqrt(3), time_budget_s=budget, rng=rng,
                   strategies=strategies)
    return res.q if res.success else None


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--targets", type=int, default=1000)
    p.add_argument("--budget", type=float, default=0.005, help="TRAC-IK timeout and modsynth's first budget [s]")
    p.add_argument("--mine-budget", type=float, default=0.05, help="modsynth's second budget [s]")
    args = p.parse_args()
    for name, dh in DESIGNS.items():
        run_design(name, dh, args.targets, args.budget, args.mine_budget)


if __name__ == "__main__":
    main()
