"""Issue 11 fuzz: a hypothesis stream of specs, valid and near-valid with extreme values.

Every example goes through the real API (TestClient over a real SQLite file): the answer is
a 202 or a 422 naming a field, never a 5xx.  Every accepted spec then runs through the
engine in a real forked attempt process under the memory limit (one child for the lot,
so the examples stay cheap): each ends succeeded or infeasible, with no exception and no
crash.  Specs are drawn with a tiny ``time_limit_s`` and few starts so that 500 examples
take seconds; ``MODSYNTH_FUZZ_EXAMPLES`` runs more locally.
"""
from __future__ import annotations

import json
import os

import pytest
from fastapi.testclient import TestClient
from hypothesis import HealthCheck, given, settings, strategies as st

from modsynth.service.app import create_app
from modsynth.service.settings import Settings
from modsynth.worker.attempt import run_attempt

EXAMPLES = int(os.environ.get("MODSYNTH_FUZZ_EXAMPLES", "500"))

EXTREME = st.sampled_from([0.0, -0.0, 1e-300, -1e-300, 1e-7, 1e-6, 0.3, -0.3, 999.9, 1000.0, 1000.1, -1e3,
                           1e300, -1e300, 1.7976931348623157e308, 5e-324])
NUMBER = st.one_of(EXTREME, st.floats(-2.0, 2.0, allow_nan=False), st.integers(-3, 3))
ODD = st.sampled_from(["0.3", True, None, [], {}, "a\x00b"])
VALUE = st.one_of(NUMBER, NUMBER, NUMBER, ODD)
VEC3 = st.one_of(st.lists(NUMBER, min_size=3, max_size=3), st.lists(VALUE, min_size=2, max_size=4))
POS = st.one_of(st.lists(st.floats(-0.6, 0.6, allow_nan=False), min_size=3, max_size=3), VEC3)
TSL = st.fixed_dictionaries({"position": POS}, optional={
    "orientation_rpy": VEC3, "position_tolerance": VALUE, "orientation_tolerance": VALUE})
BOX = st.fixed_dictionaries({"type": st.just("box"), "size": VEC3},
                            optional={"position": VEC3, "rpy": VEC3, "name": st.text(max_size=5)})
MESH = st.fixed_dictionaries({"type": st.just("mesh"), "vertices": st.lists(VEC3, min_size=3, max_size=5),
                              "faces": st.just([[0, 1, 2]])}, optional={"position": VEC3})
INTERVAL = st.one_of(st.lists(NUMBER, min_size=2, max_size=2).map(sorted), st.lists(VALUE, min_size=1, max_size=3))
CATALOG = st.one_of(
    st.fixed_dictionaries({"twist_unit": st.fixed_dictionaries({"port_holes": st.sampled_from([1, 12, 360, 361, 10**13])})}),
    st.fixed_dictionaries({"links": st.fixed_dictionaries({"parallel": st.fixed_dictionaries({"lengths_m": st.lists(
        NUMBER, min_size=1, max_size=40)})})}),
    st.fixed_dictionaries({"actuators": st.fixed_dictionaries({"L": st.fixed_dictionaries({"mass_kg": VALUE})})}),
)
SPEC = st.fixed_dictionaries(
    {"task_locations": st.lists(TSL, min_size=1, max_size=2),
     "dof_candidates": st.sampled_from([[1], [2], [1, 2], [3]]),
     "max_starts": st.integers(1, 2),
     "time_limit_s": st.sampled_from([0.01, 0.02, 0.05]),
     "planning": st.just({"time_budget_s": 0.05})},
    optional={"obstacles": st.lists(st.one_of(BOX, MESH), max_size=2), "bounds": st.fixed_dictionaries(
                  {}, optional={"a": INTERVAL, "d": INTERVAL, "theta": INTERVAL}),
              "base_pose": st.fixed_dictionaries({}, optional={"position": VEC3, "rpy": VEC3}),
              "link_width": VALUE, "position_tolerance": VALUE, "orientation_tolerance": VALUE,
              "payload_kg": VALUE, "name": st.one_of(st.text(max_size=8), st.just("x" * 201)),
              "catalog": CATALOG})


@pytest.fixture(scope="module")
def client(tmp_path_factory: pytest.TempPathFactory):
    s = Settings(data_dir=tmp_path_factory.mktemp("fuzz"), rate_per_min=0)
    with TestClient(create_app(s), raise_server_exceptions=False) as c:
        yield c


def _run_all(specs: list[dict]):
    """The engine on each stored spec (in the attempt child): (status, reason) each."""
    def engine(_progress):
        from modsynth.engine.spec import TaskSpec
        from modsynth.engine.pipeline import run_design

        out = []
        for spec in specs:
            try:
                r = run_design(TaskSpec.model_validate(spec)).result
                out.append((r.get("status"), r.get("reason")))
            except Exception as e:  # noqa: BLE001 - the test reports it
                out.append(("raised", f"{type(e).__name__}: {e}"))
        return out
    return run_attempt(engine, lambda *a: None, lambda: False, memory_mb=4096)


def test_fuzzed_specs_are_202_or_422_and_accepted_ones_end_cleanly(client: TestClient) -> None:
    accepted: list[dict] = []

    @given(spec=SPEC)
    @settings(max_examples=EXAMPLES, deadline=None, database=None, suppress_health_check=list(HealthCheck))
    def post(spec: dict) -> None:
        r = client.post("/designs", content=json.dumps(spec).encode(), headers={"content-type": "application/json"})
        assert r.status_code in (202, 422), (r.status_code, r.text, spec)
        body = r.json()
        if r.status_code == 422:
            assert body["code"] == "invalid_request" and body["fields"] and all(f["field"] for f in body["fields"])
        else:
            accepted.append(client.get(f"/designs/{body['id']}/spec").json())

    post()
    assert len(accepted) >= 20, f"only {len(accepted)} accepted: the stream is too far from valid"
    outcomes = _run_all(accepted)
    print(f"{len(accepted)} accepted; outcomes: {sorted({o[0] for o in outcomes})}")
    bad = [(spec, o) for spec, o in zip(accepted, outcomes) if o[0] not in ("succeeded", "infeasible")]
    assert not bad, bad[:3]
