"""The ``dronerange`` command line: one app, subcommands registered by subsystems.

Bad input raises a :class:`~dronerange.errors.DroneRangeError`; :func:`main`
turns it into a one-line ``error: ...`` on stderr and exit code 2.
"""

from __future__ import annotations

import importlib
import json
import os
from dataclasses import dataclass, replace
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any

import typer

from dronerange import cli_options as opt
from dronerange import constants as k
from dronerange import fleet_cli as fleet_opt
from dronerange.cli_paths import check_output, prepare_output
from dronerange.configuration import Configuration
from dronerange.errors import DroneRangeError, ParameterError, as_typed, check_seed
from dronerange.layout import layout
from dronerange.physics.options import spec_with_physics
from dronerange.progress import progress_bar

if TYPE_CHECKING:
    from dronerange.maps import World
    from dronerange.sim import FleetSettings, SimulationResult, SimulationSettings

app = typer.Typer(
    help="Learn the range of delivery drones by exploration (simulate, plan, serve).",
    no_args_is_help=False,  # bare `dronerange` is a one-line usage error (main)
    pretty_exceptions_enable=False,
    add_completion=False,
)

# Subsystems add their commands through ``register(app)`` in these modules.
COMMAND_MODULES = (
    "dronerange.cli_map",
    "dronerange.experiments.commands",
    "dronerange.service.commands",
    "dronerange.calibration.commands",
    "dronerange.plugins",
)

# One run keeps a result row per request in memory: 10 million rows is ~2 GB.
MAX_REQUESTS = 10_000_000

MapOption = Annotated[str, typer.Option("--map", help="Map spec, e.g. random:n=200,seed=3, "
                                                     "grid:n=15, city:berlin.")]


def _show_version(value: bool) -> None:
    if value:
        from dronerange.about import version_line
        from dronerange.engines import describe

        typer.echo(f"{version_line()} ({describe()})")
        raise typer.Exit()


@app.callback()
def _root(
    version: Annotated[bool, typer.Option(
        "--version", callback=_show_version, is_eager=True,
        help="Print the installed version and exit.")] = False,
    data_dir: opt.DataDirOption = None,
) -> None:
    """Learn the range of delivery drones by exploration (simulate, plan, serve)."""
    opt.apply_data_dir(data_dir)  # also an option of each command that loads a map
    opt.one_line_warnings()


def config_from_options(payload_kg: float, wind_speed: float, wind_dir_deg: float
                        ) -> Configuration:
    """The configuration the ``--payload-kg``, ``--wind-speed`` and wind direction options name."""
    return Configuration(payload_kg, wind_speed, wind_dir_deg)


@dataclass
class SimulateOptions:
    """``dronerange simulate``'s options: the map, the run, the files, the fleet."""

    map_spec: MapOption = "random:seed=1"
    physics: opt.PhysicsOption = None
    drone: opt.DroneOption = None
    strategy: opt.StrategyOption = "frontier"
    belief: opt.BeliefOption = "paper"
    requests: Annotated[int, typer.Option(help="Number of delivery requests.")] = 1000
    seed: Annotated[int, typer.Option(help="Run seed (the map's seed is in the spec).")] = 0
    alpha: Annotated[float, typer.Option(help="Virtual budget increase (0.1 = +10%).")
                     ] = k.ALPHA
    beta: Annotated[float, typer.Option(help="Frontier-expansion probability.")] = k.BETA
    phi: Annotated[float, typer.Option(help="Success-probability threshold.")] = k.PHI
    eval_every: Annotated[int, typer.Option(
        help="0: evaluate after every request at its configuration; N: every N requests "
             "on a fixed panel.")] = 0
    panel_size: opt.PanelSizeOption = opt.DEFAULT_PANEL_SIZE
    data_dir: opt.DataDirOption = None
    budget_j: opt.BudgetOption = None
    out: Annotated[Path | None, typer.Option(help="Write result rows (.csv or .parquet).")
                   ] = None
    plot: Annotated[Path | None, typer.Option(help="Write the learning curves (.png/.svg/.pdf).")
                    ] = None
    save_belief: Annotated[Path | None, typer.Option(
        help="Write the final belief (.npz; format in docs/core.md).")] = None
    as_json: Annotated[bool, typer.Option("--json", help="Print one JSON object.")] = False
    drones: fleet_opt.DronesOption = None
    rate_per_h: fleet_opt.RatePerHOption = None
    turnaround_s: fleet_opt.TurnaroundOption = None
    max_wait_s: fleet_opt.MaxWaitOption = None
    live_telemetry: fleet_opt.LiveTelemetryOption = False
    bases: fleet_opt.BasesOption = None
    bases_at: fleet_opt.BasesAtOption = None
    prior_from_fit: Annotated[bool, typer.Option(
        "--prior-from-fit", help="With --physics FIT.json (calibrate --out): widen the "
                                 "belief prior's sigma by the fit's predictive spread.")
                              ] = False
    engine: opt.EngineOption = None

    def checked(self) -> SimulateOptions:
        """Every option checked before the map is built or any file is made.

        The map spec gains the physics and drone keys, the output paths their suffixes.
        """
        physics = self.physics
        if self.prior_from_fit:
            if physics is None or not physics.lower().endswith(".json"):
                raise ParameterError("--prior-from-fit needs --physics FIT.json (a model file "
                                     "written by `dronerange calibrate --out`)")
            physics += "+prior"  # physics/fitprior.py
        spec = spec_with_physics(self.map_spec, physics, self.drone)
        check_seed(self.seed, "--seed")
        if self.requests > MAX_REQUESTS:
            raise ParameterError(f"--requests must be at most {MAX_REQUESTS:,} (each request "
                                 f"keeps a result row), got {self.requests}")
        out, plot, save_belief = self.out, self.plot, self.save_belief
        if out is not None:
            out = check_output(out, "--out", suffixes=(".csv", ".parquet"))
        if plot is not None:
            plot = check_output(plot, "--plot", suffixes=(".png", ".svg", ".pdf"),
                                default_suffix=".png")
        if save_belief is not None:
            save_belief = check_output(save_belief, "--save-belief", suffixes=(".npz",),
                                       default_suffix=".npz")
        return replace(self, map_spec=spec, physics=physics, out=out, plot=plot,
                       save_belief=save_belief)

    def settings(self) -> SimulationSettings:
        """The run's settings: strategy, belief, requests, seed, alpha, beta, phi, panel."""
        from dronerange.sim import SimulationSettings

        return SimulationSettings(strategy=self.strategy, belief=self.belief,
                                  requests=self.requests, seed=self.seed, alpha=self.alpha,
                                  beta=self.beta, phi=self.phi, eval_every=self.eval_every,
                                  panel_size=self.panel_size)

    def fleet(self) -> FleetSettings | None:
        """The fleet's settings, or None without any fleet option (the per-request loop)."""
        return fleet_opt.fleet_settings(
            drones=self.drones, rate_per_h=self.rate_per_h, turnaround_s=self.turnaround_s,
            max_wait_s=self.max_wait_s, live_telemetry=self.live_telemetry, bases=self.bases,
            bases_at=self.bases_at)

    def write(self, result: SimulationResult, world: World, settings: SimulationSettings
              ) -> list[Path]:
        """The files asked for (rows, plot, belief); their paths."""
        if self.out is not None:
            from dronerange.experiments.provenance import write_rows

            write_rows(result.rows, prepare_output(self.out, "--out"), world=world,
                       settings=settings)
        if self.plot is not None:
            from dronerange.plots import plot_run

            labelled = {**result.summary, "map": self.map_spec}  # the title: the spec as typed
            plot_run(result.rows, labelled, prepare_output(self.plot, "--plot"))
        if self.save_belief is not None:
            from dronerange.belief import save_belief as write_belief

            prepare_output(self.save_belief, "--save-belief")
            write_belief(result.belief, self.save_belief, map_fingerprint=world.fingerprint,
                         spec=world.spec)
        return [path for path in (self.out, self.plot, self.save_belief) if path is not None]

    def show(self, summary: dict[str, Any]) -> None:
        """The summary as a table (or one JSON object with --json)."""
        if self.as_json:
            typer.echo(json.dumps(summary))
            return
        from rich.console import Console
        from rich.table import Table

        table = Table(title=f"{self.strategy} / {self.belief} on {self.map_spec} "
                            f"(seed {self.seed})",
                      caption="recall, precision, edge coverage: at the last evaluation")
        table.add_column("metric")
        table.add_column("value", justify="right")
        for key, value in summary.items():
            table.add_row(key, opt.format_summary_value(key, value, label=self.map_spec))
        Console().print(table)


@app.command()
@opt.options_object(SimulateOptions)
def simulate(options: SimulateOptions) -> None:
    """Run one seeded simulation and print its summary (a fleet with --drones etc.).

    The summary's recall, precision and edge coverage are those of the last evaluation:
    at the last request's configuration (--eval-every 0) or on the panel (--eval-every N).
    """
    from dronerange.fleet_cli import run_simulation
    from dronerange.maps import load_world, spec_with_budget
    from dronerange.strategies import make_strategy

    o = options.checked()
    settings, fleet = o.settings(), o.fleet()
    chosen = make_strategy(o.strategy)
    opt.apply_data_dir(o.data_dir)
    world = load_world(spec_with_budget(o.map_spec, o.budget_j),
                       engine=opt.apply_engine(o.engine))
    with progress_bar(o.requests, f"{o.strategy} on {o.map_spec}", unit="requests") as advance:
        result = run_simulation(world, settings, fleet, strategy=chosen, progress=advance)
    written = o.write(result, world, settings)
    o.show(result.summary)
    if not o.as_json:
        for path in written:
            typer.echo(f"wrote {path}")


@app.command()
def reachable(
    map_spec: MapOption = "random:seed=1",
    physics: opt.PhysicsOption = None,
    drone: opt.DroneOption = None,
    payload_kg: opt.PayloadOption = 0.0,
    wind_speed: opt.WindSpeedOption = 0.0,
    wind_dir_deg: opt.WindDirectionOption = 0.0,
    data_dir: opt.DataDirOption = None,
    budget_j: opt.BudgetOption = None,
    geojson: opt.GeoJsonOption = None,
    gpkg: opt.GpkgOption = None,
    load_belief: Annotated[Path | None, typer.Option(
        "--load-belief", help="A belief saved by `simulate --save-belief FILE` on the same map: "
                               "--geojson and --gpkg then carry the learned set and P.")] = None,
    phi: Annotated[float, typer.Option(help="Success-probability threshold of the learned "
                                            "set (with --load-belief).")] = k.PHI,
    as_json: Annotated[bool, typer.Option("--json", help="Print the full layout as JSON.")
                       ] = False,
) -> None:
    """The truly reachable set at one configuration, with the energies behind it."""
    map_spec = spec_with_physics(map_spec, physics, drone)
    from dronerange.maps import load_world, spec_with_budget

    config = config_from_options(payload_kg, wind_speed, wind_dir_deg)
    if not 0.0 <= phi <= 1.0:  # as map does, whether or not --load-belief uses it
        raise ParameterError(f"--phi must be in [0, 1], got {phi}")
    if geojson is not None:
        geojson = check_output(geojson, "--geojson", suffixes=opt.GEOJSON_SUFFIXES)
    if gpkg is not None:
        gpkg = check_output(gpkg, "--gpkg", suffixes=opt.GPKG_SUFFIXES)
    opt.apply_data_dir(data_dir)
    world = load_world(spec_with_budget(map_spec, budget_j))
    data = layout(world, config)
    belief = None
    if load_belief is not None:
        from dronerange.belief import load_belief as read_belief

        belief = read_belief(load_belief, world.graph, map_fingerprint=world.fingerprint)
    written = []
    if geojson is not None or gpkg is not None:
        from dronerange.geo import write_exports

        with as_typed("geojson", "gpkg"):
            written = write_exports(world, config, geojson=geojson, gpkg=gpkg, belief=belief,
                                    phi=phi, label=map_spec)
    if as_json:
        typer.echo(json.dumps(data))
        return
    n_dest = world.graph.n_nodes - 1
    typer.echo(f"map {map_spec}: {world.graph.n_nodes} nodes, {world.graph.n_edges} edges, "
               f"base {world.graph.base}, budget {world.budget_j:.0f} J")
    typer.echo(f"truly reachable at payload {config.payload_kg} kg, wind {config.wind_speed} "
               f"m/s from {config.wind_direction_deg} deg: {len(data['reachable'])} of "
               f"{n_dest} destinations")
    for path in written:
        typer.echo(f"wrote {path}")


def _register_subsystems() -> None:
    for module in COMMAND_MODULES:
        try:
            mod = importlib.import_module(module)
        except ModuleNotFoundError as exc:
            if exc.name is not None and module.startswith(exc.name):
                continue
            raise
        mod.register(app)


_register_subsystems()


def _click_error(exc: BaseException) -> tuple[str, int] | None:
    """The message and exit code of a click usage error, whichever click raised it.

    typer < 0.26 raises the ``click`` package's exceptions, typer >= 0.26 those of its
    own copy (``typer._click``). Both follow click's API (``format_message()``,
    ``exit_code``), so this recognises them by shape, not by class: a lock refresh
    that changes which click typer uses cannot bring tracebacks back.
    """
    names = {cls.__name__ for cls in type(exc).__mro__}
    if "Abort" in names:
        return "aborted", 1
    fmt = getattr(exc, "format_message", None)
    code = getattr(exc, "exit_code", None)
    if "ClickException" not in names or not callable(fmt) or not isinstance(code, int):
        return None
    ctx = getattr(exc, "ctx", None)
    path = str(getattr(ctx, "command_path", "") or "")
    where = path.partition(" ")[2]
    prefix = f"{where}: " if where else ""
    subcommands = getattr(getattr(ctx, "command", None), "commands", None)
    if "NoArgsIsHelpError" in names or (subcommands and str(fmt()).startswith("Missing com")):
        # No command given: the message of this error is the whole help page.
        listed = ", ".join(sorted(subcommands or {}))
        return f"{prefix}missing command, one of: {listed} (see {path or 'dronerange'} --help)", 2
    return prefix + " ".join(str(fmt()).split()), code


def _exit_code(exc: BaseException) -> int:
    code = getattr(exc, "exit_code", getattr(exc, "code", 0))
    return code if isinstance(code, int) else (0 if code is None else 1)


def _explain(exc: BaseException) -> tuple[str | None, int]:
    """The one-line message (None: say nothing) and exit code for what ``app`` raised."""
    if isinstance(exc, DroneRangeError):
        return str(exc), 2
    if isinstance(exc, KeyboardInterrupt):
        return "interrupted", 130
    if isinstance(exc, OSError):  # the file system refused a read or write midway
        where = f"{exc.filename}: " if exc.filename else ""
        return f"{where}{exc.strerror or exc}", 2
    if isinstance(exc, MemoryError):
        return "out of memory; choose a smaller map or fewer requests", 2
    found = _click_error(exc)
    if found is not None:  # code 0: e.g. --help raised as an exception by some clicks
        return (None, 0) if found[1] == 0 else found
    if type(exc).__name__ == "Exit":  # typer.Exit / click.exceptions.Exit
        return None, _exit_code(exc)
    return (f"internal error ({type(exc).__name__}: {exc}); please report it "
            "(DRONERANGE_DEBUG=1 shows the traceback)", 1)


def main(argv: list[str] | None = None) -> None:
    """Console entry point: one-line ``error: ...`` with exit code 2, never a traceback.

    Bad input (a :class:`~dronerange.errors.DroneRangeError` or a click usage error)
    exits 2, an interrupt 130. Anything else is a bug: one line naming it and exit 1;
    ``DRONERANGE_DEBUG=1`` shows its traceback.
    """
    try:
        app(args=argv, standalone_mode=False)
    except SystemExit as exc:
        raise SystemExit(_exit_code(exc)) from None
    except BaseException as exc:
        message, code = _explain(exc)
        if code == 1 and os.environ.get("DRONERANGE_DEBUG"):
            raise
        if message is not None:
            typer.echo(f"error: {message}", err=True)
        raise SystemExit(code) from None


if __name__ == "__main__":
    main()
