"""The OpenAPI document, made truthful: security, refusals, the map's ranges, integer bounds.

FastAPI builds the document from the routes; :func:`truthful_openapi` fixes it up once.
The Guard (an ASGI middleware, not a route dependency) checks tokens, Host headers and
body sizes, so their refusals are added by hand; ranges that depend on the map served
(node and edge ids, the base, the drone's payload) are written in; and FastAPI's
document model holds bounds as floats, so integer bounds are written back as integers.
"""

from __future__ import annotations

from typing import Any

from fastapi import FastAPI

from dronerange.graph import Graph
from dronerange.service.http import PUBLIC_PATHS

BOUNDS = ("minimum", "maximum", "exclusiveMinimum", "exclusiveMaximum")


def truthful_openapi(app: FastAPI, *, private_reads: bool, graph: Graph,
                     payload_max_kg: float) -> None:
    """Security where the Guard asks for the token, and the refusals it can answer.

    The Guard (not a route dependency) checks the token, so the document is fixed up
    once: POSTs always need the bearer token; reads only under ``private_reads``, and
    never ``/health``. Every operation can be refused with 400 (a Host header not
    served) and 413 (a body over the limit), and 401 when it needs the token. The map's
    own ranges are declared (node and edge ids, the base, the drone's payload), so a
    value the schema calls valid is one the service takes; integer bounds are integers.
    """
    build = app.openapi

    def openapi() -> dict[str, Any]:
        if app.openapi_schema is not None:
            return app.openapi_schema
        doc = build()
        for path, item in doc.get("paths", {}).items():
            for method, op in item.items():
                secured = method != "get" or (private_reads and path not in PUBLIC_PATHS)
                answers = op.setdefault("responses", {})
                if secured:
                    op["security"] = [{"HTTPBearer": []}]
                    answers.setdefault("401", _ref_answer("missing or wrong bearer token"))
                else:
                    op.pop("security", None)
                answers.setdefault("400", _ref_answer("a Host header this server does not "
                                                      "serve, or malformed JSON"))
                answers.setdefault("413", _ref_answer("request body larger than the limit"))
                if "422" in answers:  # FastAPI's default says detail is a list; ours is text
                    answers["422"] = _ref_answer(answers["422"].get("description", "invalid"),
                                                 errors=True)
        _map_ranges(doc.get("components", {}).get("schemas", {}), graph, payload_max_kg)
        _integer_bounds(doc)
        app.openapi_schema = doc
        return doc

    app.openapi = openapi  # type: ignore[method-assign]


def _ref_answer(description: str, *, errors: bool = False) -> dict[str, Any]:
    properties: dict[str, Any] = {"detail": {"type": "string"}}
    if errors:
        properties["errors"] = {"type": "array", "items": {"type": "object"}}
    return {"description": description, "content": {"application/json": {"schema": {
        "type": "object", "properties": properties, "required": ["detail"]}}}}


def _map_ranges(schemas: dict[str, Any], graph: Graph, payload_max_kg: float) -> None:
    """Node ids ``0..n-1`` but not the base, edge ids ``0..m-1``, the drone's payload."""
    request = schemas.get("DeliveryRequest", {}).get("properties", {})
    if "destination" in request:
        request["destination"].update(maximum=graph.n_nodes - 1,
                                      **{"not": {"const": int(graph.base)}})
    if "payload_kg" in request:
        request["payload_kg"]["maximum"] = float(payload_max_kg)
    measurement = schemas.get("MeasurementIn", {}).get("properties", {})
    if "edge" in measurement:
        measurement["edge"]["maximum"] = graph.n_edges - 1


def _integer_bounds(node: Any) -> None:
    """Every bound of an integer schema as a JSON integer (``500``, not ``500.0``)."""
    if isinstance(node, dict):
        if node.get("type") == "integer":
            for key in BOUNDS:
                value = node.get(key)
                if isinstance(value, float) and value.is_integer():
                    node[key] = int(value)
        for value in node.values():
            _integer_bounds(value)
    elif isinstance(node, list):
        for value in node:
            _integer_bounds(value)
