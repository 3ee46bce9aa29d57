"""Issue 11 items 4, 9 and 11 (part): finite but absurd numbers, oversize catalogs and coerced
types are refused at the door (HTTP 422), naming the field; the old code accepted each one."""
from __future__ import annotations

import copy

import pytest
from fastapi.testclient import TestClient

from modsynth.service.app import create_app
from modsynth.engine.modules.catalog import default_catalog_dict
from modsynth.service.settings import Settings
from tests.service_harness import PAPER_SPEC, TINY_SPEC

MESH = {"type": "mesh", "vertices": [[0, 0, 0], [0.1, 0, 0], [0, 0.1, 0]], "faces": [[0, 1, 2]],
        "position": [1.0, 1.0, 0.0]}


@pytest.fixture(scope="module")
def client(tmp_path_factory: pytest.TempPathFactory):
    settings = Settings(data_dir=tmp_path_factory.mktemp("ranges"))
    with TestClient(create_app(settings)) as c:
        yield c


def _catalog(path: str, value: object) -> dict:
    cat = copy.deepcopy(default_catalog_dict())
    node = cat
    *head, last = path.split(".")
    for k in head:
        node = node[k]
    node[last] = value
    return cat


def _with(spec: dict, path: str, value: object) -> dict:
    """``spec`` with the dotted ``path`` (list indexes as numbers) set to ``value``."""
    out = copy.deepcopy(spec)
    node = out
    *head, last = path.split(".")
    for k in head:
        node = node[int(k)] if isinstance(node, list) else node.setdefault(k, {})
    if isinstance(node, list):
        node[int(last)] = value
    else:
        node[last] = value
    return out


MESH_SPEC = {**TINY_SPEC, "obstacles": [MESH]}
BOX_SPEC = {**TINY_SPEC, "obstacles": [{"type": "box", "size": [0.1, 0.1, 0.1], "position": [1, 1, 0]}]}

# (spec, the field the 422 must name): each was accepted (202) before issue 11
CASES = [
    (_with(MESH_SPEC, "obstacles.0.vertices.1", [1e200, 0.0, 0.0]), "obstacles.0.mesh.vertices"),
    (_with(TINY_SPEC, "task_locations.0.position", [1e300, 0.0, 0.0]), "task_locations.0.position"),
    (_with(TINY_SPEC, "task_locations.0.position_tolerance", 1e-300), "task_locations.0.position_tolerance"),
    (_with(TINY_SPEC, "task_locations.0.orientation_rpy", [1e300, 0.0, 0.0]), "task_locations.0.orientation_rpy"),
    (_with(TINY_SPEC, "position_tolerance", 1e-300), "position_tolerance"),
    (_with(TINY_SPEC, "orientation_tolerance", 1e-300), "orientation_tolerance"),
    (_with(BOX_SPEC, "obstacles.0.size", [1e300, 1.0, 1.0]), "obstacles.0.box.size"),
    (_with(BOX_SPEC, "obstacles.0.size", [1e-300, 1.0, 1.0]), "obstacles.0.box.size"),
    (_with(BOX_SPEC, "obstacles.0.position", [0.0, 0.0, 1e300]), "obstacles.0.box.position"),
    (_with(BOX_SPEC, "obstacles.0.rpy", [0.0, 0.0, 1e300]), "obstacles.0.box.rpy"),
    (_with(BOX_SPEC, "obstacles.0.name", "x" * 201), "obstacles.0.box.name"),
    (_with(MESH_SPEC, "obstacles.0.position", [1e300, 0.0, 0.0]), "obstacles.0.mesh.position"),
    (_with(TINY_SPEC, "base_pose.position", [0.0, 1e300, 0.0]), "base_pose.position"),
    (_with(TINY_SPEC, "bounds.a", [0.0, 1e300]), "bounds.a"),
    (_with(TINY_SPEC, "bounds.d", [-1e300, 0.5]), "bounds.d"),
    (_with(TINY_SPEC, "bounds.theta", [-1e300, 1.0]), "bounds.theta"),
    (_with(TINY_SPEC, "link_width", 1e-300), "link_width"),
    (_with(TINY_SPEC, "time_limit_s", 1e-300), "time_limit_s"),
    # "0.3" and true are not numbers
    (_with(TINY_SPEC, "task_locations.0.position", ["0.3", 0.0, 0.3]), "task_locations.0.position.0"),
    (_with(TINY_SPEC, "payload_kg", True), "payload_kg"),
    # catalogs: the count of lengths multiplies the search, port_holes the enumeration
    (_with(TINY_SPEC, "catalog", _catalog("links.parallel.lengths_m.value", [0.01 * (i + 1) for i in range(80)])),
     "catalog"),
    (_with(TINY_SPEC, "catalog", _catalog("links.parallel.lengths_m.value", [0.1, 1e300])), "catalog"),
    (_with(TINY_SPEC, "catalog", _catalog("twist_unit.port_holes", 10**13)), "catalog"),
    (_with(TINY_SPEC, "catalog", _catalog("actuators.L.mass_kg", 1e300)), "catalog"),
]


@pytest.mark.parametrize("spec,field", CASES, ids=[f for _, f in CASES])
def test_extreme_value_is_422_naming_the_field(client: TestClient, spec: dict, field: str) -> None:
    r = client.post("/designs", json=spec)
    assert r.status_code == 422, r.text
    body = r.json()
    assert body["code"] == "invalid_request"
    assert any(f["field"] == field or f["field"].startswith(field + ".") for f in body["fields"]), body
    if field == "catalog":  # the nested catalog field is named inside the message
        assert body["fields"][0]["message"], body


def test_values_at_the_documented_limits_are_accepted(client: TestClient) -> None:
    edge = _with(BOX_SPEC, "obstacles.0.position", [1000.0, -1000.0, 0.0])
    edge = _with(edge, "position_tolerance", 1e-6)
    edge = _with(edge, "task_locations.0.orientation_rpy", [0.0, 3.1416, -6.2832])
    edge = _with(edge, "catalog", _catalog("links.parallel.lengths_m.value", [0.01 * (i + 1) for i in range(32)]))
    r = client.post("/designs", json=edge)
    assert r.status_code == 202, r.text
    assert client.post("/designs", json=PAPER_SPEC).status_code == 202  # the paper case is well inside


def test_a_catalog_at_the_limit_keeps_a_short_time_limit() -> None:
    """Issue 11 item 4: a catalog of 32 + 32 link lengths (the most accepted) with
    ``time_limit_s`` 1 s.  Before, one SLSQP solve of the search ran past the deadline
    (4.8 s in all); the solvers now check it at every evaluation."""
    import time

    from modsynth.engine.spec import TaskSpec
    from modsynth.engine.pipeline import run_design

    cat = _catalog("links.parallel.lengths_m.value", [0.01 * (i + 1) for i in range(32)])
    cat["links"]["perpendicular"]["lengths_m"]["value"] = [0.01 * (i + 1) for i in range(32)]
    spec = TaskSpec.model_validate({**PAPER_SPEC, "catalog": cat, "time_limit_s": 1.0})
    t0 = time.monotonic()
    r = run_design(spec).result
    took = time.monotonic() - t0
    assert r["status"] == "infeasible" and "time limit of 1.0 s" in r["reason"], r["reason"]
    assert took < 2.5, took
