"""Snapshot test: the paper case and CoBRA PTP_3 give the outputs in ``tests/data/golden/``
(``result.json`` and every artifact, timings aside; see :mod:`tests.golden` for what is
normalized and why).

It shows a restructure changes no output.  When behaviour changes on purpose, regenerate
with ``.venv/bin/python -m tests.golden --update`` and say why in the commit.
"""
from __future__ import annotations

import difflib
import json

import pytest

from tests.golden import CASES, GOLDEN, PLATFORM_FILE, compare, outputs_of, platform, snapshot


@pytest.fixture(autouse=True)
def same_platform() -> None:
    """A snapshot holds on the platform it was made on (tests.golden.platform); on another
    one the outputs differ in the last bits and then in the designs, so the test says so
    and is skipped rather than failing on a difference the code did not make."""
    made_on = json.loads(PLATFORM_FILE.read_text())
    if made_on != platform():
        pytest.skip(f"the snapshots were made on {made_on}, this is {platform()}: "
                    "regenerate them with `python -m tests.golden --update` on unchanged code")


def _assert_matches(case: str, got: dict[str, str]) -> None:
    diff = compare(case, got)
    detail = []
    for name in diff[:3]:
        want = (GOLDEN / case / name).read_text() if (GOLDEN / case / name).exists() else ""
        detail += list(difflib.unified_diff(want.splitlines(), got.get(name, "").splitlines(),
                                            f"golden/{name}", f"now/{name}", lineterm="", n=1))[:40]
    assert diff == [], f"{case}: outputs differ from the snapshot in {diff}\n" + "\n".join(detail)


def test_paper_case_outputs_match_the_snapshot(paper_cli) -> None:
    # the session's one real `modsynth design examples/paper_case.json --out OUT` (tests/conftest.py)
    assert paper_cli.returncode == 0, paper_cli.stderr[-2000:]
    _assert_matches("paper_case", outputs_of(paper_cli.out))


def test_cobra_ptp3_outputs_match_the_snapshot() -> None:
    _assert_matches("cobra_PTP_3", snapshot(CASES["cobra_PTP_3"]))
