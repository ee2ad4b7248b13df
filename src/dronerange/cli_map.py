"""``dronerange map``: the command-line face of :mod:`dronerange.mapview`.

Checks the options and the output files before the map is built, draws the picture
(:func:`~dronerange.mapview.plot_map`, or :func:`~dronerange.basemap.plot_bases` with
``--bases``) and prints its counts.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated

import typer

from dronerange import cli_options as opt
from dronerange import constants as k
from dronerange import fleet_cli as fleet_opt
from dronerange.configuration import Configuration
from dronerange.errors import ParameterError, as_typed
from dronerange.mapview import picture_counts, plot_map
from dronerange.physics.options import spec_with_physics


def map_command(
    map_spec: Annotated[str, typer.Option("--map", help="Map spec, e.g. city:berlin, "
                                                        "osm:FILE.osm.pbf, grid:n=15.")
                        ] = "random:seed=1",
    physics: opt.PhysicsOption = None,
    drone: opt.DroneOption = None,
    plot: Annotated[Path | None, typer.Option(help="Write the picture (.png/.svg/.pdf).")
                    ] = None,
    payload_kg: Annotated[float, typer.Option(help="Payload in kg, [0, 1].")] = 0.0,
    wind_speed: Annotated[float, typer.Option(help="Wind speed in m/s, [0, 10].")] = 0.0,
    wind_dir_deg: opt.WindDirectionOption = 0.0,
    belief_file: Annotated[Path | None, typer.Option(
        "--load-belief", "--belief-file",
        help="A belief saved by `simulate --save-belief FILE` on the same map: adds the "
             "learned reachable set and the frontier set.")] = None,
    phi: Annotated[float, typer.Option(help="Success-probability threshold of the learned "
                                            "set.")] = k.PHI,
    data_dir: opt.DataDirOption = None,
    budget_j: opt.BudgetOption = None,
    geojson: opt.GeoJsonOption = None,
    gpkg: opt.GpkgOption = None,
    as_json: Annotated[bool, typer.Option("--json", help="Print the counts as JSON.")
                       ] = False,
    bases: fleet_opt.BasesOption = None,
    bases_at: fleet_opt.BasesAtOption = None,
) -> None:
    """Draw a map: graph, base, truly reachable set (and learned / frontier sets).

    With ``--bases``/``--bases-at`` the picture shows every base and colours each node
    by the base that serves it (dronerange/basemap.py, docs/fleet.md).
    """
    map_spec = spec_with_physics(map_spec, physics, drone)
    from dronerange.belief import load_belief
    from dronerange.maps import load_world, spec_with_budget

    if not 0.0 <= phi <= 1.0:
        raise ParameterError(f"--phi must be in [0, 1], got {phi}")
    if plot is not None:
        from dronerange.cli_paths import check_output

        plot = check_output(plot, "--plot", suffixes=(".png", ".svg", ".pdf"),
                            default_suffix=".png")  # as simulate --plot: savefig by suffix
    if geojson is not None:
        from dronerange.cli_paths import check_output

        geojson = check_output(geojson, "--geojson", suffixes=opt.GEOJSON_SUFFIXES)
    if gpkg is not None:
        from dronerange.cli_paths import check_output

        gpkg = check_output(gpkg, "--gpkg", suffixes=opt.GPKG_SUFFIXES)
    opt.apply_data_dir(data_dir)
    config = Configuration(payload_kg, wind_speed, wind_dir_deg)
    several = fleet_opt.fleet_settings(bases=bases, bases_at=bases_at)  # checks both
    if several is not None and plot is None:
        raise ParameterError("--bases/--bases-at colour the picture by serving base; "
                             "add --plot FILE.png")
    world = load_world(spec_with_budget(map_spec, budget_j))
    if several is not None:
        from dronerange.sim.bases import place_bases

        place_bases(world, count=several.bases or 1, at=several.bases_at)  # ids, before files
    belief = None
    if belief_file is not None:
        belief = load_belief(belief_file, world.graph, map_fingerprint=world.fingerprint)
    if plot is not None:
        from dronerange.cli_paths import prepare_output

        prepare_output(plot, "--plot")
        if several is None:
            picture = plot_map(world, config, plot, belief=belief, phi=phi, title=map_spec)
        else:
            from dronerange.basemap import plot_bases

            picture = picture_counts(world, config, belief=belief, phi=phi)
            served = plot_bases(world, config, plot, count=several.bases,
                                at=several.bases_at, title=map_spec)
    else:
        picture = picture_counts(world, config, belief=belief, phi=phi)
    if geojson is not None or gpkg is not None:
        from dronerange.geo import write_exports

        with as_typed("geojson", "gpkg"):
            write_exports(world, config, geojson=geojson, gpkg=gpkg, belief=belief, phi=phi,
                          label=map_spec)
    if as_json:
        typer.echo(json.dumps(picture.as_dict()))
        return
    report = world.graph.report
    typer.echo(f"map {map_spec}: {picture.n_nodes} nodes, {picture.n_edges} edges, base "
               f"{picture.base}, budget {picture.budget_j:.0f} J ({report.describe()})")
    typer.echo(f"truly reachable: {picture.truly_reachable} of {picture.n_nodes - 1} "
               f"destinations")
    if picture.learned_reachable is not None:
        typer.echo(f"learned reachable: {picture.learned_reachable} (recall "
                   f"{picture.recall:.3f}, precision {picture.precision:.3f}); frontier set: "
                   f"{picture.frontier}")
    if plot is not None and several is not None:
        typer.echo(f"bases {served['bases']}: destinations served {served['served']}, by none "
                   f"{served['unserved']}")
    for path in (plot, geojson, gpkg):
        if path is not None:
            typer.echo(f"wrote {path}")


def register(app: typer.Typer) -> None:
    """Add ``dronerange map``."""
    app.command("map")(map_command)
