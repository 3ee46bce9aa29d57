"""The OpenAPI contract: the committed document matches the app, and schemathesis
fuzzes every operation (bounded) without a 5xx and with responses matching the schema."""
from __future__ import annotations

import json
from pathlib import Path

import pytest
import schemathesis
from fastapi.testclient import TestClient
from schemathesis.checks import ignored_auth, positive_data_acceptance
from hypothesis import HealthCheck, given, settings

from modsynth.service.app import create_app
from modsynth.service.settings import Settings
from modsynth.worker.serve import DEFAULT_OPENAPI, openapi_text

ROOT = Path(__file__).resolve().parent.parent


def test_committed_openapi_matches_the_app() -> None:
    committed = (ROOT / DEFAULT_OPENAPI).read_text()
    assert json.loads(committed) == json.loads(openapi_text()), (
        "openapi/openapi.json is stale: run `modsynth openapi` (or `make openapi`)")


def test_every_operation_has_a_hand_written_operation_id_and_summary() -> None:
    """Issue 25, item 9: generated clients call operations by ``operationId``; FastAPI's generated
    ones (``get_urdf_designs__design_id__urdf_get``, summary "Get Urdf") are replaced by names
    written per route: camelCase, unique, and a summary that is not the function name title-cased."""
    import re
    from fastapi.routing import APIRoute
    app = create_app(Settings())
    titled = {r.name.replace("_", " ").title() for r in app.routes if isinstance(r, APIRoute)}
    doc = json.loads(openapi_text())
    ids = [op["operationId"] for ops in doc["paths"].values() for op in ops.values()]
    assert len(ids) == len(set(ids)) and len(ids) >= 26, ids
    for path, ops in doc["paths"].items():
        for method, op in ops.items():
            assert re.fullmatch(r"[a-z]+(?:[A-Z][a-z0-9]*)*", op["operationId"]), (method, path, op["operationId"])
            assert op.get("summary") and op["summary"] not in titled, (method, path, op.get("summary"))


def test_every_error_response_uses_the_one_error_shape() -> None:
    doc = json.loads(openapi_text())
    for path, ops in doc["paths"].items():
        for method, op in ops.items():
            for status, resp in op["responses"].items():
                if int(status) >= 400:
                    ref = resp["content"]["application/json"]["schema"]["$ref"]
                    assert ref == "#/components/schemas/ErrorBody", (method, path, status)
    assert "413" in doc["paths"]["/designs"]["post"]["responses"]


OPERATIONS = [op.ok() for op in schemathesis.openapi.from_path(str(ROOT / DEFAULT_OPENAPI))
              .get_all_operations()]


@pytest.fixture(scope="module")
def api_schema(tmp_path_factory: pytest.TempPathFactory):
    app = create_app(Settings(data_dir=tmp_path_factory.mktemp("schemathesis"), max_body_bytes=64 * 1024,
                              readyz_workers=False, rate_per_min=0))  # no worker here: /readyz 503 would be right
    with TestClient(app):  # runs the lifespan: the store is open for every generated call
        yield schemathesis.openapi.from_asgi("/openapi.json", app)


@pytest.mark.timeout(120)
@pytest.mark.parametrize("label", [op.label for op in OPERATIONS])
def test_api_conforms_to_its_schema(api_schema, label: str) -> None:
    """Bounded: 25 examples per operation (positive and negative data), no deadline."""
    method, path = label.split(" ", 1)
    operation = api_schema[path][method]

    @given(case=operation.as_strategy())
    @settings(max_examples=25, deadline=None, suppress_health_check=list(HealthCheck),
              database=None)
    def run(case: schemathesis.Case) -> None:
        # TaskSpec has rules JSON Schema cannot state (bounds lo <= hi, sorted DoF candidates,
        # mesh faces indexing existing vertices): a schema-valid body may rightly get a 422
        # naming the field, so "positive data is accepted" is the one check left out.
        # auth is off here (no MODSYNTH_API_KEYS): a request without a key is rightly served,
        # so "the declared API key is enforced" is left to tests/test_hardening_auth.py
        case.call_and_validate(excluded_checks=[positive_data_acceptance, ignored_auth])

    run()
