"""Map sets, profiles, and the plan (maps x seeds x settings) of an experiment.

Map sets:

* ``synthetic`` — the paper's 10 random graphs (``random:seed=1..10``: 200 nodes,
  5 nearest neighbours, 1 km square) and 10 grids (``grid:n=15,seed=1..10``);
* ``paper`` — ``synthetic`` plus the OSM cities whose data files are present
  (:func:`dronerange.osm.city_specs`); synthetic only, with a note, when the OSM
  support or its data is absent;
* ``smoke`` — two tiny maps for tests.

A profile fixes maps x seeds x requests and the evaluation cadence; every field
can be overridden from the command line (:func:`make_plan`).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, TypedDict, Unpack

from dronerange import constants as k
from dronerange.errors import ParameterError, option_message

if TYPE_CHECKING:
    from dronerange.experiments.sweep import Job

PAPER_ALPHAS = (0.0, 0.1, 0.2, 0.3, 0.4, 0.5)
FIGURE_STRATEGIES = ("shortest-path", "frontier", "optimal", "random")
TABLE_STRATEGIES = ("shortest-path", "frontier")

SYNTHETIC_MAPS = (tuple(f"random:seed={s}" for s in range(1, 11))
                  + tuple(f"grid:n=15,seed={s}" for s in range(1, 11)))
SMOKE_MAPS = ("random:n=40,k=4,seed=1", "grid:n=7,seed=1")


def city_maps(data_dir: str | Path | None = None) -> tuple[list[str], str]:
    """The OSM city specs at hand, and a note saying what was (not) found."""
    try:
        from dronerange import osm
    except ModuleNotFoundError as exc:
        if exc.name != "dronerange.osm":
            return [], f"OSM cities left out: {exc.name} is not installed (pip install " \
                       "'dronerange[osm]')"
        return [], "OSM cities left out: this installation has no dronerange.osm module"
    finder = getattr(osm, "city_specs", None)
    if finder is None:
        return [], "OSM cities left out: dronerange.osm has no city_specs()"
    specs = list(finder(data_dir))
    if not specs:
        return [], "OSM cities left out: no city data files were found"
    return specs, f"{len(specs)} OSM cities"


def map_set(name: str, data_dir: str | Path | None = None) -> tuple[list[str], str]:
    """The specs of a named map set (or of ``SPEC;SPEC;...``) and a note about it."""
    if name == "synthetic":
        return list(SYNTHETIC_MAPS), "10 random graphs + 10 grids"
    if name == "smoke":
        return list(SMOKE_MAPS), "2 tiny maps (tests)"
    if name == "paper":
        cities, note = city_maps(data_dir)
        return list(SYNTHETIC_MAPS) + cities, f"10 random graphs + 10 grids; {note}"
    specs = [s.strip() for s in name.split(";") if s.strip()]
    if not specs or not all(":" in s for s in specs):
        raise ParameterError(f"maps {name!r}: give paper, synthetic, smoke or map specs "
                             "separated by ';' (e.g. 'grid:n=15,seed=1;random:seed=2')")
    return specs, f"{len(specs)} maps given"


def first_of_each_kind(specs: Sequence[str], per_kind: int | None) -> list[str]:
    """The first ``per_kind`` specs of each map kind (all when ``None``), in order."""
    if per_kind is None:
        return list(specs)
    counts: dict[str, int] = {}
    chosen = []
    for spec in specs:
        kind = spec.split(":", 1)[0]
        if counts.get(kind, 0) < per_kind:
            counts[kind] = counts.get(kind, 0) + 1
            chosen.append(spec)
    return chosen


@dataclass(frozen=True)
class Profile:
    """Maps x seeds x requests and the evaluation cadence of one experiment size."""

    name: str
    maps: str
    maps_per_kind: int | None
    seeds: tuple[int, ...]
    figure_requests: int
    table_requests: int
    eval_every: int
    panel_size: int
    about: str


PROFILES = {
    "smoke": Profile("smoke", "smoke", None, (1, 2), 200, 100, 50, 4,
                     "two tiny maps x 2 seeds, a few hundred requests (tests; seconds)"),
    "quick": Profile("quick", "synthetic", 3, (1, 2, 3, 4), 5000, 2000, 100, 8,
                     "3 random graphs + 3 grids x 4 seeds, the paper's request counts "
                     "(under 15 minutes on 2 cores)"),
    "paper": Profile("paper", "paper", None, tuple(range(1, 21)), 5000, 2000, 250, 8,
                     "every map of the set x 20 seeds, the paper's request counts"),
}


def get_profile(name: str) -> Profile:
    """The profile named ``name``; an unknown name raises listing the known ones."""
    try:
        return PROFILES[name]
    except KeyError:
        raise ParameterError(f"unknown profile {name!r}; known profiles: "
                             f"{', '.join(PROFILES)}") from None


@dataclass(frozen=True)
class Plan:
    """Everything an experiment runs: maps x seeds x strategies x settings."""

    profile: str
    maps: tuple[str, ...]
    maps_note: str
    seeds: tuple[int, ...]
    figure_requests: int
    table_requests: int
    eval_every: int
    panel_size: int
    phi: float = k.PHI
    beta: float = k.BETA
    alphas: tuple[float, ...] = PAPER_ALPHAS
    figure_strategies: tuple[str, ...] = FIGURE_STRATEGIES
    table_strategies: tuple[str, ...] = TABLE_STRATEGIES
    beliefs: tuple[str, ...] = ("paper",)
    table_beliefs: tuple[str, ...] | None = None  # None: the same as ``beliefs``
    early_every: int = 0  # > 0: also evaluate every early_every requests up to early_until
    early_until: int = 0

    def __post_init__(self) -> None:
        if not self.maps:
            raise ParameterError("the plan has no maps; check maps")
        if not self.seeds:
            raise ParameterError("the plan has no seeds; check seeds")
        for name in ("figure_requests", "table_requests", "eval_every", "panel_size"):
            if getattr(self, name) < 1:
                raise ParameterError(f"{name} must be >= 1, "
                                     f"got {getattr(self, name)}")
        if self.early_every and not 1 <= self.early_every <= self.early_until \
                <= self.figure_requests:
            raise ParameterError(f"early {self.early_every}:{self.early_until}: give "
                                 "EVERY:UNTIL with 1 <= EVERY <= UNTIL <= the figure's "
                                 f"requests ({self.figure_requests}), e.g. 10:500")

    def _job(self, spec: str, seed: int, strategy: str, belief: str, requests: int,
             alpha: float) -> Job:
        from dronerange.experiments.sweep import Job
        return Job.of(spec, seed, strategy=strategy, belief=belief, requests=requests,
                      alpha=alpha, beta=self.beta, phi=self.phi, eval_every=self.eval_every,
                      panel_size=self.panel_size)

    def figure_jobs(self) -> list[Job]:
        """Experiment 1: every strategy and belief at alpha 0, ``figure_requests`` each."""
        from dronerange.maps import normalise_spec

        return [self._job(normalise_spec(m), s, st, b, self.figure_requests, 0.0)
                for b in self.beliefs for st in self.figure_strategies
                for m in self.maps for s in self.seeds]

    def early_jobs(self) -> list[Job]:
        """The figure's runs cut at ``early_until`` requests, evaluated every ``early_every``.

        A run's first m requests are an m-request run: the learning curve's start at a
        finer cadence, for the cost of ``early_until`` requests a run.
        """
        from dronerange.experiments.sweep import Job
        if not self.early_every:
            return []
        from dronerange.maps import normalise_spec

        return [Job.of(normalise_spec(m), s, strategy=st, belief=b,
                       requests=self.early_until, alpha=0.0, beta=self.beta, phi=self.phi,
                       eval_every=self.early_every, panel_size=self.panel_size)
                for b in self.beliefs for st in self.figure_strategies
                for m in self.maps for s in self.seeds]

    @property
    def can_reuse_figure(self) -> bool:
        """Whether the table's alpha = 0 runs can be read off the figure's runs.

        Rows never depend on later requests, so the state after ``table_requests``
        of a ``figure_requests`` run is the end state of a ``table_requests`` run,
        provided the figure's run is evaluated there.
        """
        return (self.figure_requests >= self.table_requests
                and self.table_requests % self.eval_every == 0)

    def table_jobs(self, *, reuse_figure: bool) -> list[Job]:
        """Experiment 2: each alpha, ``table_requests`` each.

        Alpha 0 comes from the figure's runs when ``reuse_figure`` and
        :attr:`can_reuse_figure`.
        """
        from dronerange.maps import normalise_spec

        jobs: list[Job] = []
        for b in self.table_beliefs or self.beliefs:
            for st in self.table_strategies:
                for a in self.alphas:
                    n = self.table_requests
                    if a == 0.0 and reuse_figure and self.can_reuse_figure \
                            and st in self.figure_strategies:
                        n = self.figure_requests
                    jobs.extend(self._job(normalise_spec(m), s, st, b, n, a)
                                for m in self.maps for s in self.seeds)
        return jobs

    def as_dict(self) -> dict[str, Any]:
        """Every field as JSON-able values (tuples as lists)."""
        return {f.name: (list(v) if isinstance(v := getattr(self, f.name), tuple) else v)
                for f in dataclasses.fields(self)}

    def metadata(self, **extra: Any) -> dict[str, Any]:
        """What a points file made from this plan records (Parquet key-value metadata).

        Every field of the plan (:meth:`as_dict`: profile, maps, seeds, strategies,
        beliefs, request counts, cadence, panel, ``phi``, ``beta``, alphas, the early
        cadence) and the package version; ``extra`` adds to them.
        """
        from dronerange.experiments.provenance import package_version

        return {**self.as_dict(), "dronerange_version": package_version(), **extra}

    def describe(self) -> str:
        """One line on what the plan runs: maps, seeds, requests and the cadence."""
        return (f"profile {self.profile}: {len(self.maps)} maps ({self.maps_note}) x "
                f"{len(self.seeds)} seeds ({_seed_text(self.seeds)}); figure "
                f"{self.figure_requests} requests, table {self.table_requests}; evaluated every "
                f"{self.eval_every} requests on a panel of {self.panel_size} configurations; "
                f"phi {self.phi}, beta {self.beta}; beliefs {', '.join(self.beliefs)}"
                + (f" (table: {', '.join(self.table_beliefs)})"
                   if self.table_beliefs and self.table_beliefs != self.beliefs else ""))


def _seed_text(seeds: Sequence[int]) -> str:
    s = list(seeds)
    if s == list(range(s[0], s[0] + len(s))):
        return f"{s[0]}..{s[-1]}" if len(s) > 1 else str(s[0])
    return ",".join(map(str, s))


def parse_seeds(text: str) -> tuple[int, ...]:
    """``"5"`` = 1..5, ``"3-7"`` = 3..7, ``"1,4,9"`` = those seeds.

    >>> parse_seeds("3"), parse_seeds("2-4"), parse_seeds("7,1")
    ((1, 2, 3), (2, 3, 4), (7, 1))
    """
    text = text.strip()
    try:
        if "," in text:
            return tuple(int(p) for p in text.split(",") if p.strip())
        if "-" in text[1:]:
            lo, hi = text.split("-", 1)
            seeds = tuple(range(int(lo), int(hi) + 1))
        else:
            seeds = tuple(range(1, int(text) + 1))
    except ValueError:
        raise ParameterError(f"seeds {text!r}: give a count (5), a range (3-7) or a list "
                             "(1,4,9)") from None
    if not seeds:
        raise ParameterError(f"seeds {text!r} names no seed")
    return seeds


# ``reproduce curves`` by default evaluates every 10 requests for the first 500, or for all
# of a shorter run (the smoke profile's 200): every profile's defaults run.
DEFAULT_EARLY = (10, 500)


def default_early(figure_requests: int) -> tuple[int, int]:
    """The default ``--early`` of a plan with ``figure_requests``: 10:500, capped by the run.

    >>> default_early(5000), default_early(200), default_early(4)
    ((10, 500), (10, 200), (4, 4))
    """
    until = min(DEFAULT_EARLY[1], figure_requests)
    return min(DEFAULT_EARLY[0], until), until


def parse_early(text: str) -> tuple[int, int]:
    """``"10:500"`` -> ``(10, 500)``: evaluate every 10 requests for the first 500.

    >>> parse_early("10:500")
    (10, 500)
    """
    every, sep, until = text.partition(":")
    try:
        if not sep:
            raise ValueError(text)
        every_n, until_n = int(every), int(until)
        if (every_n, until_n) != (0, 0) and not (every_n >= 1 and until_n >= every_n):
            raise ValueError(text)
        return every_n, until_n
    except ValueError:
        raise ParameterError(f"early {text!r}: give EVERY:UNTIL in requests, e.g. "
                             "10:500") from None


def parse_list(text: str, option: str) -> tuple[str, ...]:
    """The comma-separated values of ``option``; none raises :class:`ParameterError`."""
    items = tuple(p.strip() for p in text.split(",") if p.strip())
    if not items:
        raise ParameterError(f"{option} needs at least one value")
    return items


def parse_specs(text: str, option: str) -> tuple[str, ...]:
    """Comma-separated plug-in specs, each with its options: ``frontier,safe-gp:beta=2,phi=0.9``.

    A part with ``=`` but no ``:`` is one more option of the spec before it, so a list of
    strategies (or beliefs) and their options reads as one value.

    >>> parse_specs("frontier,safe-gp:beta=2,phi=0.9,thompson", "--strategy")
    ('frontier', 'safe-gp:beta=2,phi=0.9', 'thompson')
    """
    specs: list[str] = []
    for part in parse_list(text, option):
        if "=" in part and ":" not in part:
            if not specs:
                raise ParameterError(f"{option} {text!r}: an option {part!r} needs a name "
                                     "before it (name:key=value)")
            specs[-1] += "," + part
        else:
            specs.append(part)
    return tuple(specs)


def parse_floats(text: str, option: str) -> tuple[float, ...]:
    """The comma-separated numbers of ``option``; a non-number raises :class:`ParameterError`."""
    try:
        values = tuple(float(p) for p in parse_list(text, option))
    except ValueError:
        raise ParameterError(f"{option} {text!r}: give numbers separated by commas "
                             "(fractions: 0.1 = 10%)") from None
    return values


class PlanOverrides(TypedDict, total=False):
    """The fields :func:`make_plan` can override (``None`` keeps the profile's)."""

    maps: str | None
    maps_per_kind: int | None
    seeds: str | None
    figure_requests: int | None
    table_requests: int | None
    eval_every: int | None
    panel_size: int | None
    phi: float | None
    beta: float | None
    alphas: str | None
    figure_strategies: str | None
    table_strategies: str | None
    beliefs: str | None
    table_beliefs: str | None
    data_dir: str | Path | None
    early: str | None
    budget_j: float | None


# Overrides parsed from their command-line text: plan field(s) and parser.
_PARSED: dict[str, tuple[str, Any]] = {
    "alphas": ("alphas", lambda v: parse_floats(v, "alphas")),
    "figure_strategies": ("figure_strategies", lambda v: parse_specs(v, "figure_strategies")),
    "table_strategies": ("table_strategies", lambda v: parse_specs(v, "table_strategies")),
    "beliefs": ("beliefs", lambda v: parse_specs(v, "beliefs")),
    "table_beliefs": ("table_beliefs", lambda v: parse_specs(v, "table_beliefs")),
}


def make_plan(profile: str, **overrides: Unpack[PlanOverrides]) -> Plan:
    """A profile's plan with any field of :class:`PlanOverrides` overridden.

    >>> make_plan("smoke", seeds="3", phi=0.9).seeds, make_plan("smoke", phi=0.9).phi
    ((1, 2, 3), 0.9)
    """
    unknown = sorted(set(overrides) - set(PlanOverrides.__annotations__))
    if unknown:
        raise ParameterError(f"make_plan: unknown option(s) {', '.join(unknown)}")
    o: dict[str, Any] = {key: v for key, v in overrides.items() if v is not None}
    for key in ("figure_requests", "table_requests", "eval_every", "panel_size",
                "maps_per_kind"):  # 0 is a value, not "the profile's": refuse it
        if key in o and o[key] < 1:
            raise ParameterError(option_message(key, "must be >= 1", o[key]))
    p = get_profile(profile)
    specs, note = map_set(o.get("maps") or p.maps, o.get("data_dir"))
    per_kind = o.get("maps_per_kind", p.maps_per_kind if "maps" not in o else None)
    chosen = first_of_each_kind(specs, per_kind)
    if len(chosen) < len(specs):
        note += f"; the first {per_kind} of each kind"
    if "budget_j" in o:  # a physical battery on every map instead of the calibrated share
        from dronerange.maps import spec_with_budget

        chosen = [spec_with_budget(spec, o["budget_j"]) for spec in chosen]
        note += f"; budget {float(o['budget_j']):g} J on every map"
    else:
        note += "; budget calibrated per map (about 60% of destinations reachable)"
    plan = Plan(profile=p.name, maps=tuple(chosen), maps_note=note,
                seeds=parse_seeds(o["seeds"]) if o.get("seeds") else p.seeds,
                figure_requests=o.get("figure_requests") or p.figure_requests,
                table_requests=o.get("table_requests") or p.table_requests,
                eval_every=o.get("eval_every") or p.eval_every,
                panel_size=o.get("panel_size") or p.panel_size)
    changes: dict[str, Any] = {key: o[key] for key in ("phi", "beta") if key in o}
    for key, (field_name, parse) in _PARSED.items():
        if key in o:
            changes[field_name] = parse(o[key])
    if "early" in o:
        changes["early_every"], changes["early_until"] = (
            default_early(plan.figure_requests) if o["early"] == "default"
            else parse_early(o["early"]))
    return dataclasses.replace(plan, **changes) if changes else plan
