"""Time the import of the CoBRA CNC tasks (PTP_2: the DMU mesh, 4,334 faces; PTP_3: the
Quaser mesh, 748) against a baseline in the same run: parsing the same ASCII STL text
with plain Python (the least any import must do).  Prints seconds and the ratio.

    .venv/bin/python bench/cobra_import.py
"""
from __future__ import annotations

import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT / "tests" / "data" / "cobra"


def baseline(stl: Path) -> float:
    t = time.perf_counter()
    v = [[float(x) for x in line.split()[1:4]] for line in stl.read_text().splitlines()
         if line.lstrip().startswith("vertex")]
    assert v
    return time.perf_counter() - t


def main() -> None:
    with tempfile.TemporaryDirectory() as tmp:
        for name in ("PTP_2", "PTP_3"):
            task = DATA / "simple" / f"{name}.json"
            stl = DATA / json.loads(task.read_text())["obstacles"][0]["collision"][0]["parameters"]["file"]
            # a fresh process: what a user's `modsynth import-cobra` costs, interpreter and imports included
            t = time.perf_counter()
            subprocess.run([sys.executable, "-m", "modsynth.worker.cli", "import-cobra", str(task), "--out",
                            f"{tmp}/{name}.json"], cwd=ROOT, check=True, capture_output=True)
            cli = time.perf_counter() - t
            code = ("import time, json; t = time.perf_counter(); from engine.importers.cobra import convert_task; "
                    "from worker.cobra_command import cobra_reader; from pathlib import Path; import trimesh; "
                    f"p = Path({str(task)!r}); t1 = time.perf_counter(); "
                    "convert_task(json.loads(p.read_text()), cobra_reader(p, None)); "
                    "print(t1 - t, time.perf_counter() - t1)")
            imports, conv = map(float, subprocess.run([sys.executable, "-c", code], cwd=ROOT, check=True,
                                                      capture_output=True, text=True).stdout.split())
            base = baseline(stl)
            print(f"{name}: import-cobra command {cli:.3f} s (module imports {imports:.3f} s); conversion with "
                  f"the mesh read {conv:.3f} s; baseline STL text parse {base:.3f} s; ratio {conv / base:.1f}")


if __name__ == "__main__":
    main()
