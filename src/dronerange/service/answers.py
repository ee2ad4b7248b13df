"""The API's answers as pydantic models: every JSON response has a type in the OpenAPI document.

The routes return plain dictionaries (what the state builds and the log stores); FastAPI
validates them against these models and serialises the fields that are set, so an answer
is exactly its dictionary, and a generated client (openapi-python-client) gets typed
objects. Keys that only some answers carry (``drone_id``, ``deadline``, ``geojson``, the
fields a report gained over time) are optional; an answer may carry more keys than its
model names (they are served as they are, never dropped).
"""

from __future__ import annotations

from typing import Any, Literal

from pydantic import BaseModel, ConfigDict


def typed(model: Any) -> dict[str, Any]:
    """A route's ``response_model`` keywords: ``model``, serialising the keys that are set."""
    return {"response_model": model, "response_model_exclude_unset": True}


class Answer(BaseModel):
    """The base of every answer: more keys than declared are kept."""

    model_config = ConfigDict(extra="allow")


class Health(Answer):
    """``GET /health``: liveness; what this base serves unless reads are private."""

    status: Literal["ok"]
    private_reads: bool
    map: str | None = None
    label: str | None = None
    fingerprint: str | None = None
    budget_j: float | None = None
    budget_source: str | None = None
    strategy: str | None = None
    belief: str | None = None
    replayed_reports: int | None = None


class MapNode(Answer):
    """One node of ``/map``: metres, and the OSM id and WGS84 position when known."""

    id: int
    x: float
    y: float
    osm_id: int | None = None
    lon: float | None = None
    lat: float | None = None


class MapEdge(Answer):
    """One directed edge of ``/map``."""

    id: int
    u: int
    v: int
    length_m: float
    heading_deg: float


class MapDocument(Answer):
    """``GET /map``: the layout, the budget and the settings of this base."""

    map: str
    fingerprint: str
    graph_sha256: str
    budget_j: float
    budget_source: str
    base: int
    nodes: list[MapNode]
    edges: list[MapEdge]
    phi: float
    strategy: str
    belief: str


class Trip(Answer):
    """A trip's node and edge sequences, outbound and back."""

    outbound_nodes: list[int]
    return_nodes: list[int]
    outbound_edges: list[int]
    return_edges: list[int]


class TelemetryAnswer(Answer):
    """A report's (or an abort's) answer."""

    delivery_id: int
    success: bool
    delivered: bool
    energy_used_j: float
    budget_j: float
    predicted_energy_j: float | None
    measurements: int
    residual_z: float | None = None
    held: bool | None = None
    held_reason: str | None = None
    aborted: bool | None = None


class DeliveryAnswer(Answer):
    """``POST /deliveries``: the decision, the trip and, when accepted, the deadline."""

    id: int
    destination: int
    payload_kg: float
    wind_speed: float
    wind_direction_deg: float
    accepted: bool
    reason: str | None
    trip_kind: str | None
    trip: Trip | None
    predicted_energy_j: float | None
    decision_probability: float
    success_probability: float
    budget_j: float
    drone_id: int | None = None
    planned_duration_s: float | None = None
    deadline: str | None = None


class DeliveryRecord(DeliveryAnswer):
    """A stored delivery with its telemetry answer (``null`` until reported)."""

    telemetry: TelemetryAnswer | None


class Coverage(Answer):
    """``GET /coverage``: per-node success probability, ``D^t`` and its frontier."""

    payload_kg: float
    wind_speed: float
    wind_direction_deg: float
    phi: float
    budget_j: float
    base: int
    measurements: int
    probability: list[float]
    expected_energy_j: list[float]
    reachable: list[int]
    frontier: list[int]
    geojson: dict[str, Any] | None = None
    base_name: str | None = None  # with ?base=NAME: the base whose coverage this is


class Stats(Answer):
    """``GET /stats``: counts and rates since the log began."""

    deliveries: int
    accepted: int
    reported: int
    measurements: int
    acceptance_rate: float
    success_rate: float
    delivery_rate: float
    parcels_delivered: int
    aborted: int


class BeliefDigest(Answer):
    """``GET /belief``: equal digests, equal beliefs; ``seq``: the last report applied."""

    belief: str
    measurements: int
    digest: str
    seq: int


class BaseDoc(Answer):
    """One base of the log: where it stands, when it was last seen, how far it has applied."""

    name: str
    node: int
    this: bool
    started_at: str
    last_seen: str
    last_seen_s: float
    alive: bool
    applied_seq: int


class Bases(Answer):
    """``GET /bases``: the bases sharing this log (one with SQLite)."""

    base: str
    log_seq: int
    bases: list[BaseDoc]


class FlightDoc(Answer):
    """One flight in the air."""

    delivery_id: int
    drone_id: int | None
    deadline: str | None
    overdue: bool
    destination: int
    payload_kg: float
    wind_speed: float
    wind_direction_deg: float
    trip_kind: str | None
    outbound_edges: list[int]
    return_edges: list[int]


class Fleet(Answer):
    """``GET /fleet``: the flights in the air, the drones flying them, how many are late."""

    in_flight: int
    drones_in_flight: list[int]
    overdue: int
    flights: list[FlightDoc]


class LegendEntry(Answer):
    """One category of the page's legend."""

    key: str
    label: str
    colour: str


class View(Answer):
    """``GET /view``: the page's label, legend and frame."""

    label: str
    map: str
    lonlat: bool
    legend: list[LegendEntry]
    max_frames: int


class Frame(Answer):
    """One snapshot of the learned area."""

    reports: int
    measurements: int
    probability: list[float]
    reachable: list[int]
    frontier: list[int]


class History(Answer):
    """``GET /history``: snapshots after 0, N, 2N, ... reports and now."""

    payload_kg: float
    wind_speed: float
    wind_direction_deg: float
    phi: float
    every: int
    reports: int
    base: int
    frames: list[Frame]


class QuarantineRule(Answer):
    """The quarantine's thresholds (docs/service.md)."""

    z_max: float
    relative_slack: float
    window: int
    quarantine_after: int


class HeldReport(Answer):
    """A report held out of the belief."""

    delivery_id: int
    seq: int
    z: float | None
    reason: str


class QuarantinedDrone(Answer):
    """A drone quarantined or holding reports."""

    drone_id: int | None
    quarantined: bool
    since_seq: int | None
    reports: int
    extreme_reports: int
    recent_extreme: int
    held: list[HeldReport]


class Quarantine(Answer):
    """``GET /quarantine``: the rule and the drones it holds."""

    rule: QuarantineRule
    drones: list[QuarantinedDrone]


class Settled(Answer):
    """``POST /quarantine/release`` and ``/discard``."""

    drone_id: int | None
    action: Literal["release", "discard"]
    learned: int
