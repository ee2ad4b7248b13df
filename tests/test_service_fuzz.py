"""schemathesis against the live app: the OpenAPI document is the truth about the server.

Seeded and bounded (about 300 cases over every operation, valid and invalid inputs):
no server error, every status and body as documented, the content types as documented,
and invalid input refused. Each operation runs against one service with deliveries and
telemetry in its log, so the reads and the telemetry POST meet real ids too.
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
import schemathesis
from fastapi.testclient import TestClient
from hypothesis import HealthCheck, given, seed, settings
from hypothesis.errors import Unsatisfiable

from _helpers import as_report
from dronerange.service.app import create_app
from dronerange.service.client import telemetry_for
from dronerange.service.state import ServiceSettings, ServiceState

TOKEN = "fuzz-token"
CASES_PER_OPERATION = 40  # 8 operations: ~320 cases
schemathesis.checks.load_all_checks()
# Every check schemathesis has (conformance of statuses, content types, headers and bodies,
# positive data accepted, negative data rejected, methods and their Allow header, ...);
# the response time check is off unless given a limit, which a shared CI machine cannot
# promise.
CHECKS = [check for check in schemathesis.checks.CHECKS.get_all()
          if check is not schemathesis.checks.max_response_time]


@pytest.fixture
def live_state(tmp_path: Path) -> Iterator[ServiceState]:
    """A service with deliveries and telemetry in its log (the app's lifespan closes it)."""
    folder = tmp_path
    state = ServiceState(ServiceSettings(map_spec="grid:n=4,seed=1",
                                         db_path=folder / "log.sqlite3",
                                         strategy="shortest-path", seed=3))
    from dronerange.configuration import Configuration

    for node in state.graph.destinations[:6]:
        answer = state.request_delivery(int(node), Configuration(0.2, 2.0, 30.0))
        if answer["accepted"] and answer["id"] % 2:
            state.report(answer["id"], as_report(telemetry_for(state.world, answer)))
    yield state
    state.close()


@pytest.fixture
def api(live_state: ServiceState) -> Any:
    app = create_app(live_state, token=TOKEN)
    return schemathesis.openapi.from_asgi("/openapi.json", app)


def _operations(api: Any) -> list[Any]:
    return [result.ok() for result in api.get_all_operations()]


@pytest.mark.parametrize("mode", list(schemathesis.GenerationMode), ids=str)
def test_the_api_keeps_to_its_openapi_document(api: Any, mode: Any) -> None:
    """Every operation, valid inputs then invalid ones, from one fixed seed."""
    cases = 0
    for operation in _operations(api):

        @seed(20261215)
        @settings(max_examples=CASES_PER_OPERATION // 2, deadline=None, derandomize=True,
                  suppress_health_check=list(HealthCheck), database=None)
        @given(case=operation.as_strategy(generation_mode=mode))
        def check(case: Any) -> None:
            nonlocal cases
            cases += 1
            case.call_and_validate(headers={"Authorization": f"Bearer {TOKEN}"},
                                   checks=CHECKS)

        try:
            check()
        except Unsatisfiable:  # nothing invalid to send: no parameters and no body
            raw = operation.definition.raw
            assert not raw.get("parameters") and "requestBody" not in raw, operation.label
    assert cases >= 80  # every operation was exercised


def test_the_document_says_where_the_token_is_needed(live_state: ServiceState) -> None:
    """POSTs carry the bearer scheme, public reads do not; every refusal is documented."""
    doc = TestClient(create_app(live_state, token=TOKEN)).get("/openapi.json").json()
    for path, item in doc["paths"].items():
        for method, op in item.items():
            answers = set(op["responses"])
            assert {"400", "413"} <= answers, (method, path)
            if method == "post":
                assert op["security"] == [{"HTTPBearer": []}], path
                assert {"401", "422", "503"} <= answers, path
            else:
                assert "security" not in op and "401" not in answers, (method, path)
    telemetry = doc["paths"]["/deliveries/{delivery_id}/telemetry"]["post"]["responses"]
    assert {"404", "409"} <= set(telemetry)
    body = doc["components"]["schemas"]["DeliveryRequest"]["properties"]
    assert body["payload_kg"]["maximum"] == 1.0 and body["payload_kg"]["minimum"] == 0.0
    assert body["destination"]["type"] == "integer"


def test_private_reads_are_documented_as_secured(tmp_path: Path) -> None:
    state = ServiceState(ServiceSettings(map_spec="grid:n=4,seed=1", private_reads=True,
                                         db_path=tmp_path / "log.sqlite3"))
    doc = TestClient(create_app(state, token=TOKEN)).get("/openapi.json").json()
    assert doc["paths"]["/stats"]["get"]["security"] == [{"HTTPBearer": []}]
    assert "security" not in doc["paths"]["/health"]["get"]
    state.close()
