"""Property-based fuzzing of the API from its own OpenAPI schema (schemathesis).

Bounded: a fixed number of examples per operation and no more than a few
seconds each.  Every response must be a non-5xx whose status, content type and
body the schema documents.  (Schemathesis' pytest plugin does not support
pytest 9 yet, so its strategies are driven with hypothesis directly.)
"""

from __future__ import annotations

import pytest
import schemathesis
from hypothesis import HealthCheck, Phase, given, settings
from schemathesis.checks import not_a_server_error
from schemathesis.specs.openapi.checks import (
    content_type_conformance, response_schema_conformance, status_code_conformance,
)

CHECKS = [not_a_server_error, status_code_conformance, content_type_conformance, response_schema_conformance]
OPERATIONS = ["GET /api/health", "GET /api/models", "GET /api/models/{model_id}", "POST /api/decompose",
              "POST /api/command", "POST /api/optimize", "POST /api/dynamics", "POST /api/simulate",
              "POST /api/validate", "GET /api/sessions", "POST /api/export/html", "POST /api/export/figure",
              "GET /api/robots", "POST /api/robots/pose", "POST /api/robots/inspect"]


@pytest.fixture(scope="module")
def api_schema(app_server):
    return schemathesis.openapi.from_url(f"{app_server[1].url}/openapi.json")


def test_schema_lists_every_operation(api_schema):
    found = sorted(f"{r.ok().method.upper()} {r.ok().path}" for r in api_schema.get_all_operations())
    assert found == sorted(OPERATIONS)


@pytest.mark.parametrize("operation", OPERATIONS)
def test_operation_conforms_to_its_schema(api_schema, operation):
    method, path = operation.split(" ")
    op = api_schema[path][method]

    @given(case=op.as_strategy())
    @settings(max_examples=60, deadline=None, suppress_health_check=list(HealthCheck), derandomize=True,
              phases=[Phase.explicit, Phase.generate])
    def check(case):
        case.call_and_validate(checks=CHECKS, timeout=30)

    check()
