"""Snapshot test: the paper case and CoBRA PTP_3 give the outputs in ``tests/data/golden/``
(``result.json`` and every artifact, timings aside; see :mod:`tests.golden` for what is
normalized and why).

It shows a restructure changes no output.  When behaviour changes on purpose, regenerate
with ``.venv/bin/python -m tests.golden --update`` and say why in the commit.
"""
from __future__ import annotations

import difflib

import pytest

from tests.golden import CASES, GOLDEN, compare, snapshot


@pytest.mark.parametrize("case", sorted(CASES))
def test_outputs_match_the_snapshot(case: str) -> None:
    got = snapshot(CASES[case])
    diff = compare(case, got)
    detail = []
    for name in diff[:3]:
        want = (GOLDEN / case / name).read_text() if (GOLDEN / case / name).exists() else ""
        detail += list(difflib.unified_diff(want.splitlines(), got.get(name, "").splitlines(),
                                            f"golden/{name}", f"now/{name}", lineterm="", n=1))[:40]
    assert diff == [], f"{case}: outputs differ from the snapshot in {diff}\n" + "\n".join(detail)
