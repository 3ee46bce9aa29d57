"""time_limit_s from process start to result written: ``modsynth design`` on 200 spheres
and 10 TSLs (tests/test_time_limit.py's scene), beside the bound the issue sets
(time_limit_s * 1.1 + 1 s); prints the wall time, the bound and their ratio.

    python bench/time_limit.py [--limit 20] [--runs 1]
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

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from tests.test_time_limit import crowded_spec  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--limit", type=float, default=20.0, help="time_limit_s [s]")
    ap.add_argument("--runs", type=int, default=1)
    args = ap.parse_args()
    bound = args.limit * 1.1 + 1.0
    print(f"{'run':>3s} {'load':>5s} {'wall s':>7s} {'bound s':>7s} {'ratio':>6s}  status / reason")
    for k in range(args.runs):
        with tempfile.TemporaryDirectory() as tmp:
            spec = Path(tmp) / "spec.json"
            spec.write_text(crowded_spec(args.limit).model_dump_json())
            load = os.getloadavg()[0]
            t0 = time.monotonic()
            subprocess.run([sys.executable, "-m", "modsynth.worker.cli", "design", str(spec), "--out", str(Path(tmp) / "out"),
                            "--quiet"], cwd=ROOT, env=dict(os.environ, PYTHONPATH=str(ROOT)), capture_output=True)
            wall = time.monotonic() - t0
            r = json.loads((Path(tmp) / "out" / "result.json").read_text())
        print(f"{k:3d} {load:5.2f} {wall:7.2f} {bound:7.2f} {wall / bound:6.3f}  {r['status']}: {r['reason'][:90]}")


if __name__ == "__main__":
    main()
