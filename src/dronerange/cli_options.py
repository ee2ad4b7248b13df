"""The command line's shared options: one spelling per concept (DESIGN §2).

The naming scheme, applied by every command:

* a **quantity** is spelled as its JSON key with dashes and its unit last
  (``--payload-kg``, ``--wind-speed``, ``--wind-direction-deg``, ``--budget-j``);
* a **model** option takes a registered name (``--strategy NAME``, ``--belief NAME``);
  a **file** option says what it does to the file: ``--load-belief FILE`` reads a saved
  belief, ``--save-belief FILE`` writes one; outputs are ``--out``, ``--plot``, ``--geojson``;
* an option is **singular** even when a sweep takes a comma-separated list of values
  (``--phi 0.9,0.95``), so a study and a single run read the same.

Old spellings (``--wind-dir-deg``, ``--belief-file``, ``--phis``, ...) still work as
aliases. Help texts list every registered strategy and belief with its one-line summary.
"""

from __future__ import annotations

import dataclasses
import functools
import inspect
import typing
from collections.abc import Callable
from pathlib import Path
from typing import Annotated, Any, TypeVar

import typer

from dronerange import constants as k


def _first_line(obj: object) -> str:
    doc = (getattr(obj, "__doc__", None) or "").strip()
    return doc.splitlines()[0].rstrip(".") if doc else ""


def _registry_help(kind: str) -> str:
    """``• id = summary`` lines for every registered strategy or belief (``--help`` texts)."""
    import importlib

    module = importlib.import_module("dronerange.strategies" if kind == "strategy"
                                     else "dronerange.belief")
    registry = getattr(module, f"{kind.upper()}_REGISTRY", None)
    if registry is not None:
        lines = [(spec_id, registry.spec(spec_id).summary) for spec_id in registry.ids()]
    else:  # a plain id -> class mapping (before the package has a registry)
        lines = [(name, _first_line(cls)) for name, cls in module.BELIEFS.items()]
    # A blank line before each entry: rich prints one entry per line.
    return "".join(f"\n\n• {name} = {summary.rstrip('.')}" if summary else f"\n\n• {name}"
                   for name, summary in lines)


MAP_HELP = "Map spec, e.g. random:n=200,seed=3, grid:n=15, city:berlin, osm:FILE.osm.pbf."
MapOption = Annotated[str, typer.Option("--map", help=MAP_HELP)]
PayloadOption = Annotated[float, typer.Option(
    "--payload-kg", help=f"Payload in kg, [0, {k.PAYLOAD_MAX_KG:g}].")]
WindSpeedOption = Annotated[float, typer.Option(
    "--wind-speed", help=f"Wind speed in m/s, [0, {k.WIND_SPEED_MAX:g}].")]
WindDirectionOption = Annotated[float, typer.Option(
    "--wind-direction-deg", "--wind-dir-deg",
    help="Direction the wind blows from, degrees clockwise from north (JSON: "
         "wind_direction_deg).")]
BudgetOption = Annotated[float | None, typer.Option(
    "--budget-j", help="Battery budget B in joules (default: calibrated per map so about 60% "
                       "of destinations are truly reachable).")]
DataDirOption = Annotated[Path | None, typer.Option(
    "--data-dir", help="Folder holding osm/ with the city extracts (sets "
                       "$DRONERANGE_DATA_DIR; default ../shared/data).")]
PanelSizeOption = Annotated[int, typer.Option(
    "--panel-size", min=1,
    help="Configurations in the fixed evaluation panel (with --eval-every N).")]
LoadBeliefOption = Annotated[Path | None, typer.Option(
    "--load-belief", "--belief-file",
    help="A belief saved by `simulate --save-belief FILE` on the same map.")]
GeoJsonOption = Annotated[Path | None, typer.Option(
    "--geojson", help="Write nodes and streets with their reachability as GeoJSON (lon/lat "
                      "for OSM maps) for QGIS or kepler.gl.")]
PhysicsOption = Annotated[str | None, typer.Option(
    "--physics", help="Energy model (ground truth): paper (eq. 3, default), liu "
                      "(Liu et al. 2017), or a calibrated model FILE.json.")]
DroneOption = Annotated[str | None, typer.Option(
    "--drone", help="Drone profile: m100, iris or a profile FILE.json; the budget then comes "
                    "from its battery and the payload box from its maximum payload "
                    "(default: none, the paper's drone and calibrated budget).")]
GpkgOption = Annotated[Path | None, typer.Option(
    "--gpkg", help="Write the same as a GeoPackage with 'nodes' and 'streets' layers "
                   "(column types kept) for QGIS, ArcGIS or geopandas.")]
PhiOption = Annotated[float, typer.Option("--phi", help="Success-probability threshold.")]
STRATEGY_HELP = "Strategy. " + _registry_help("strategy")
BELIEF_HELP = "Belief (energy model). " + _registry_help("belief")
StrategyOption = Annotated[str, typer.Option("--strategy", help=STRATEGY_HELP)]
BeliefOption = Annotated[str, typer.Option("--belief", help=BELIEF_HELP)]
ENGINE_HELP = ("Request engine: native (compiled) or python (the reference); both give the "
               "same rows. Default: native where it is installed.")
EngineOption = Annotated[str | None, typer.Option("--engine", help=ENGINE_HELP)]
DEFAULT_PANEL_SIZE = k.EVAL_PANEL_SIZE
GEOJSON_SUFFIXES = (".geojson", ".json")
GPKG_SUFFIXES = (".gpkg",)


Options = TypeVar("Options")


def options_object(options: type[Options]
                   ) -> Callable[[Callable[[Options], None]], Callable[..., None]]:
    """A command that takes one dataclass of options instead of one parameter per option.

    typer sees the dataclass's fields, in order, as the command's parameters (each field's
    ``Annotated`` option and default); the command gets the dataclass built from them.
    """
    hints = typing.get_type_hints(options, include_extras=True)
    params = [inspect.Parameter(f.name, inspect.Parameter.KEYWORD_ONLY, default=f.default,
                                annotation=hints[f.name])
              for f in dataclasses.fields(options)]  # type: ignore[arg-type]

    def wrap(command: Callable[[Options], None]) -> Callable[..., None]:
        @functools.wraps(command)
        def run(**values: Any) -> None:
            command(options(**values))

        run.__signature__ = inspect.Signature(params)  # type: ignore[attr-defined]
        run.__annotations__ = {p.name: p.annotation for p in params}
        return run

    return wrap


def apply_data_dir(data_dir: Path | None) -> None:
    """Point the city loaders at ``data_dir`` (what ``--data-dir`` does on every command)."""
    if data_dir is not None:
        import os

        os.environ["DRONERANGE_DATA_DIR"] = str(data_dir)


def apply_engine(engine: str | None, *, workers: bool = False) -> str:
    """Check ``--engine`` and return the engine it names (None: the default).

    Says in one line on stderr when no engine was asked for and the native one is not
    installed (the Python engine runs then). With ``workers`` the engine also becomes the
    default of this process and of the worker processes it starts (``DRONERANGE_ENGINE``).
    """
    import os
    import sys

    from dronerange.engines import ENV_VAR, fallback_note, native_available, resolve_engine

    chosen = resolve_engine(engine)
    if engine is None and not os.environ.get(ENV_VAR) and not native_available():
        print(f"note: {fallback_note()}", file=sys.stderr)
    if workers:
        os.environ[ENV_VAR] = chosen
    return chosen


def format_summary_value(key: str, value: object, *, label: str | None = None) -> str:
    """A summary value for a table: joules rounded to whole units, rates to 4 digits.

    ``label`` (the spec as the user typed it) stands in for the normalised ``map``.

    >>> format_summary_value("budget_j", 12621.83), format_summary_value("recall", 0.912345)
    ('12,622', '0.9123')
    """
    if key == "map" and label:
        return label
    if isinstance(value, float):
        return f"{value:,.0f}" if key.endswith("_j") else f"{value:.4f}"
    return str(value)


def one_line_warnings() -> None:
    """Show the library's warnings as one ``warning: ...`` line on stderr (no source line)."""
    import sys
    import warnings

    def show(message: Warning | str, category: type[Warning], filename: str, lineno: int,
             file: object = None, line: str | None = None) -> None:
        print(f"warning: {message}", file=sys.stderr)

    warnings.showwarning = show  # type: ignore[assignment]
