"""The API's request and error bodies, as the OpenAPI document shows them.

Numbers are strict: a float field takes a JSON number (an integer too) but never
a string (``"0.5"``, ``"5_0"``) or a boolean; an integer field takes only a JSON
integer (``3``, or ``3.0``, which JSON Schema calls an integer too). Every range the
server enforces statically is in the schema, and the document adds the map's own (node and
edge ids, the base, the drone's payload: :mod:`dronerange.service.openapi`); the per-edge
energy bounds are in the descriptions and checked by the service with a 422 that says
which.
"""

from __future__ import annotations

from typing import Annotated, Any, Literal

from fastapi import Query
from pydantic import BaseModel, BeforeValidator, ConfigDict, Field, StrictBool

from dronerange import constants as k

MAX_ID = 2**53 - 1  # the largest integer every JSON client reads exactly


def _json_integer(value: Any) -> Any:
    """A JSON integer: ``3`` or ``3.0`` (JSON Schema calls both integers), never ``"3"``."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ValueError("must be a JSON integer")
    if isinstance(value, float):
        if not value.is_integer():
            raise ValueError("must be a JSON integer")
        return int(value)
    return value


# The bounds before the validator, so that the JSON schema shows them as minimum/maximum.
StrictId = Annotated[int, Field(ge=0, le=MAX_ID), BeforeValidator(_json_integer)]
Degrees = Annotated[float, Field(strict=True, allow_inf_nan=False, ge=-1e9, le=1e9)]
Joules = Annotated[float, Field(strict=True, allow_inf_nan=False, ge=0.0, le=1e15)]
# A configuration and a threshold as query parameters (GET /coverage, GET /history).
PayloadQuery = Annotated[float, Query(ge=0.0, le=k.PAYLOAD_MAX_KG)]
WindSpeedQuery = Annotated[float, Query(ge=0.0, le=k.WIND_SPEED_MAX)]
WindDirectionQuery = Annotated[float, Query(allow_inf_nan=False)]
PhiQuery = Annotated[float | None, Query(ge=0.0, le=1.0)]


class DeliveryRequest(BaseModel):
    """A delivery request: a destination node and the configuration it flies under."""

    model_config = ConfigDict(extra="forbid")
    destination: StrictId = Field(description="a node id of the map, not the base")
    payload_kg: Annotated[float, Field(strict=True, allow_inf_nan=False, ge=0.0,
                                       le=k.PAYLOAD_MAX_KG)] = Field(description="kg")
    wind_speed: Annotated[float, Field(strict=True, allow_inf_nan=False, ge=0.0,
                                       le=k.WIND_SPEED_MAX)] = Field(description="m/s")
    wind_direction_deg: Degrees = Field(
        description="degrees clockwise from north the wind blows from")
    drone_id: StrictId | None = Field(
        default=None, description="the drone that flies it (a fleet; docs/fleet.md): one "
                                  "delivery in flight per drone, else 409")


class MeasurementIn(BaseModel):
    """The energy one edge of the trip took, in trip order."""

    model_config = ConfigDict(extra="forbid")
    leg: Literal["outbound", "return"]
    index: Annotated[int, Field(ge=0, le=1_000_000), BeforeValidator(_json_integer)] = Field(
        description="position of the edge within its leg, from 0")
    edge: StrictId = Field(description="the edge id the trip lists at this position")
    energy_j: Joules = Field(
        description="joules; at most --max-energy-factor x the prior's upper bound for "
                    "the edge (a larger value is refused with 422)")


class TelemetryIn(BaseModel):
    """One measurement per edge of the trip in trip order, the total, and the drop."""

    model_config = ConfigDict(extra="forbid")
    measurements: list[MeasurementIn] = Field(max_length=100_000)
    delivered: StrictBool
    energy_used_j: Joules = Field(description="the sum of the measurements, in joules")


class ErrorBody(BaseModel):
    """Every refusal: what was wrong and what to fix."""

    detail: str


class ValidationErrorBody(BaseModel):
    """A body or parameter that does not match the schema (422), or malformed JSON (400)."""

    detail: str
    errors: list[dict[str, Any]] | None = None


def _error(description: str, model: type[BaseModel] = ErrorBody) -> dict[str, Any]:
    return {"model": model, "description": description}


NOT_FOUND = {404: _error("no such delivery")}
CONFLICT = {409: _error("the log already holds something else for this delivery, or a "
                        "report does not match its trip")}
INVALID = {422: _error("a value out of range, or not what the trip flew",
                       ValidationErrorBody)}
NOT_HELD = {404: _error("the drone is not quarantined and holds no reports")}
THROTTLED = {429: _error("too many costly reads from this client now; retry after "
                         "Retry-After seconds")}
UNAVAILABLE = {503: _error("the log cannot be written now (the message says why); "
                           "nothing was recorded, retry")}


# 400, 401 and 413 can answer any route: the OpenAPI document adds them to every operation
# (dronerange.service.app._truthful_openapi).


def responses(*groups: dict[int, dict[str, Any]]) -> dict[int | str, dict[str, Any]]:
    """The documented error answers of a route."""
    out: dict[int | str, dict[str, Any]] = {}
    for group in groups:
        for status, answer in group.items():
            out[status] = answer
    return out
