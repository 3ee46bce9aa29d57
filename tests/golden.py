"""Golden snapshots of whole designs: ``result.json`` and every artifact of the paper case
and of CoBRA PTP_3, for showing that a restructure changes no output.

``python -m tests.golden`` compares the current output with ``tests/data/golden/`` (exit 1
and the differing files on a mismatch); ``make golden`` (``python -m tests.golden --update``
in the Makefile's TEST_ENV) rewrites the snapshots and their ``platform.json`` (do it only
when behaviour changes on purpose, or on a new platform with unchanged code, and say why in
the commit).
``tests/test_golden.py`` runs the comparison in the suite.

A snapshot is made in-process as ``modsynth design`` makes it: :func:`run_design`, then the
views of :func:`write_design_views` (the suite reads the paper case from its one real
``modsynth design`` run instead, :func:`outputs_of`).  What is normalized, and why (everything else, every
float included, must match to the byte):

- ``seconds`` (wall-clock durations of the design, the synthesis starts, the IK calls),
  except a wait's ``seconds`` in ``waits`` (a TSL's ``dwell_s``, an input), and in
  ``paths.json`` each segment's ``planning_seconds`` (the planner's wall time) and
  ``states_checked``.  The last is timing-dependent although the path is not: a segment
  whose first attempt (within the joint limits, with continuous joints) fails runs that
  attempt until its share of the time budget, checking as many states as the clock allows;
  the second attempt is re-seeded (``engine.motion.planning.plan``), so its path repeats.  Two runs
  on unchanged main differed in exactly these fields (CoBRA PTP_3's first segment).  No
  other field depends on the clock: neither case comes near its ``time_limit_s``.
- ``stage_seconds`` and ``worker_stage_seconds`` (the wall time per stage, :mod:`engine.timings`).
- the ``search`` plot, which draws those seconds; it is left out.  The other plots
  (``joints``, ``torques``, ``clearance``) are compared by the SHA-256 of their PNG.
- ``viewer.html`` is compared as its inlined data (the JSON the page draws, with the same
  ``seconds`` keys removed), not as the page, whose scripts are the vendored three.js.
"""
from __future__ import annotations

import argparse
import hashlib
import json
import re
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
GOLDEN = ROOT / "tests" / "data" / "golden"
CASES = {"paper_case": ROOT / "examples" / "paper_case.json", "cobra_PTP_3": ROOT / "examples" / "cobra_PTP_3.json"}
#: keys whose values are wall-clock durations [s] or depend on them (see the module docstring)
TIMING_KEYS = frozenset({"seconds", "planning_seconds", "states_checked", "stage_seconds", "worker_stage_seconds"})
#: plots that draw wall-clock durations
TIMING_PLOTS = frozenset({"search.png"})
PLATFORM_FILE = GOLDEN / "platform.json"


def platform() -> dict:
    """What the floating-point results depend on besides the code: the package versions,
    the BLAS kernels and numpy's SIMD paths.  The multi-start optimization amplifies a
    last-bit difference into another design, so a snapshot holds on its platform only
    (``make test`` pins the BLAS core type and numpy's SIMD level, the Makefile's TEST_ENV)."""
    import platform as pf

    import numpy as np
    import scipy
    import scipy.linalg  # noqa: F401 (loads scipy's own BLAS: threadpool_info lists the loaded ones only)
    from numpy._core._multiarray_umath import __cpu_features__
    from threadpoolctl import threadpool_info

    return {"machine": pf.machine(), "numpy": np.__version__, "scipy": scipy.__version__,
            "blas": sorted(f"{i.get('internal_api')} {i.get('version')} {i.get('architecture')}"
                           for i in threadpool_info() if i.get("user_api") == "blas"),
            "simd": sorted(k for k, on in __cpu_features__.items() if on and k.startswith("X86_V"))}


def _strip_timing(doc, parent: str = ""):
    """``doc`` (parsed JSON) without the :data:`TIMING_KEYS`, at any depth (a wait's
    ``seconds``, its dwell, is kept)."""
    if isinstance(doc, dict):
        keep = parent == "waits"
        return {k: _strip_timing(v, k) for k, v in doc.items() if keep or k not in TIMING_KEYS}
    if isinstance(doc, list):
        return [_strip_timing(v, parent) for v in doc]
    return doc


def _json_text(doc) -> str:
    return json.dumps(_strip_timing(doc), indent=1, sort_keys=True) + "\n"


def _viewer_data(page: str) -> str:
    """The JSON payload a viewer page draws (inlined by :func:`engine.export.viewer.viewer_html`)."""
    return re.search(r'id="modsynth-data">(.*?)</script>', page, re.S).group(1)


def outputs_of(folder: Path) -> dict[str, str]:
    """The normalized outputs in a ``modsynth design --out`` folder: file name -> text
    (JSON normalized, other artifacts verbatim, PNG plots as their SHA-256 hex; the input
    ``spec.json`` left out)."""
    files = {}
    for path in sorted(folder.iterdir()):
        if path.name == "viewer.html":
            files["viewer.json"] = _json_text(json.loads(_viewer_data(path.read_text())))
        elif path.name == "plots":
            for plot in sorted(path.iterdir()):
                if plot.name not in TIMING_PLOTS:
                    files[f"plots__{plot.name}.sha256"] = hashlib.sha256(plot.read_bytes()).hexdigest() + "\n"
        elif path.name != "spec.json":
            text = path.read_text()
            files[path.name] = _json_text(json.loads(text)) if path.suffix == ".json" else text
    return files


def snapshot(spec_path: Path) -> dict[str, str]:
    """The normalized outputs of one design (:func:`outputs_of`), made in-process as
    ``modsynth design`` makes them."""
    from modsynth.worker.cli import load_spec
    from modsynth.engine.pipeline import run_design
    from modsynth.engine.task import prepare_task
    from modsynth.engine.export.viewer import write_design_views

    spec = load_spec(str(spec_path))
    task = prepare_task(spec)
    res = run_design(spec, task=task)
    with tempfile.TemporaryDirectory() as tmp:
        for name, text in {"result.json": json.dumps(res.result), **res.artifacts}.items():
            (Path(tmp) / name).write_text(text)
        write_design_views(Path(tmp), spec, res.result, res.artifacts, task)
        return outputs_of(Path(tmp))


def compare(case: str, got: dict[str, str]) -> list[str]:
    """The names of the files that differ from (or are missing in) the snapshot of ``case``."""
    folder = GOLDEN / case
    want = {p.name: p.read_text() for p in folder.iterdir()} if folder.is_dir() else {}
    return sorted(n for n in set(want) | set(got) if want.get(n) != got.get(n))


def write(case: str, files: dict[str, str]) -> None:
    folder = GOLDEN / case
    folder.mkdir(parents=True, exist_ok=True)
    for old in folder.iterdir():
        old.unlink()
    for name, text in files.items():
        (folder / name).write_text(text)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--update", action="store_true", help="rewrite the snapshots in tests/data/golden/")
    p.add_argument("cases", nargs="*", default=list(CASES), help=f"cases (default: all of {list(CASES)})")
    args = p.parse_args(argv)
    bad = 0
    for case in args.cases:
        files = snapshot(CASES[case])
        if args.update:
            write(case, files)
            PLATFORM_FILE.write_text(json.dumps(platform(), indent=1) + "\n")
            print(f"{case}: wrote {len(files)} files to {GOLDEN / case}")
            continue
        diff = compare(case, files)
        bad += bool(diff)
        print(f"{case}: " + (f"differs in {diff}" if diff else "identical"))
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
