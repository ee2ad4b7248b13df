"""``dronerange calibrate``: fit an energy model to flight logs or to a base's own log."""

from __future__ import annotations

import json
import shlex
import sys
from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import typer

from dronerange import cli_options as opt
from dronerange.errors import ParameterError, as_typed

if TYPE_CHECKING:
    from dronerange.calibration.heldout import Calibration


def calibrate_command(
    logs: Annotated[Path | None, typer.Option(
        help="Folder in the CMU M100 dataset layout (parameters.csv, flights/<id>.csv).")
    ] = None,
    db: Annotated[str | None, typer.Option(
        help="A base's log instead: sqlite:///PATH (the telemetry its belief learned; "
             "reports the service held out, a quarantined drone's, are left out).")] = None,
    model: Annotated[str, typer.Option(help="Energy model to fit: liu or paper.")] = "liu",
    drone: Annotated[str, typer.Option(
        help="Drone profile: m100 (= m100-tb48d), m100-tb47d, iris or a profile FILE.json "
             "(mass, speeds, the starting constants).")
    ] = "m100",
    folds: Annotated[int, typer.Option(help="Folds of the held-out error (over flights).")
                     ] = 5,
    out: Annotated[Path | None, typer.Option(
        help="Write the fitted model (use it as --physics FILE.json).")] = None,
    as_json: Annotated[bool, typer.Option("--json", help="Print one JSON object.")] = False,
    data_dir: opt.DataDirOption = None,
) -> None:
    """Fit a model's constants; report the held-out error, the baseline, skips and spread."""
    opt.apply_data_dir(data_dir)  # --db: the log's map may be a city's extract
    from dronerange.calibration.heldout import calibrate
    from dronerange.calibration.logs import read_logs
    from dronerange.cli_paths import check_output, prepare_output
    from dronerange.physics.drones import resolve_drone
    from dronerange.physics.models import model_to_file_dict

    if (logs is None) == (db is None):
        raise ParameterError("give exactly one of --logs DIR or --db sqlite:///PATH")
    if model not in ("liu", "paper"):
        raise ParameterError(f"--model must be liu or paper, got {model!r}")
    if folds < 2:
        raise ParameterError(f"--folds must be >= 2, got {folds}")
    if out is not None:
        out = check_output(out, "--out", suffixes=(".json",), default_suffix=".json")
    profile = resolve_drone(drone)
    assert profile is not None
    if logs is not None:
        result = calibrate(read_logs(logs), model=model, drone=profile, folds=folds)
    else:
        from dronerange.calibration.servicelog import calibrate_from_db
        from dronerange.service.store import parse_db_url
        from dronerange.service.trusted import learned_deliveries

        db = db or ""
        if not db.strip():
            raise ParameterError("--db is empty; give a base's log as sqlite:///PATH")
        if "://" in db and not db.startswith("sqlite://"):
            raise ParameterError(f"--db: calibrate reads a base's SQLite log only "
                                 f"(sqlite:///PATH), got {db!r}")
        with as_typed("db"):
            path = parse_db_url(db)
        if path.is_dir():
            raise ParameterError(f"--db: {path} is a folder; give the log file in it")
        trusted = None
        if path.is_file():  # else calibrate_from_db says so
            trusted, _ = learned_deliveries(path)  # what the base's belief learned
        result = calibrate_from_db(path, model=model, drone=profile, folds=folds,
                                   trusted=trusted)
    if out is not None:
        made_by = "dronerange " + " ".join(shlex.quote(a) for a in sys.argv[1:])
        data = model_to_file_dict(result.model, made_by=made_by, **result.file_extra())
        prepare_output(out, "--out").write_text(json.dumps(data, indent=2) + "\n")
    for warning in result.warnings:
        typer.echo(f"warning: {warning}", err=True)
    if as_json:
        typer.echo(json.dumps(result.to_json()))
        return
    for line in summary_lines(result, drone=profile.id, folds=folds):
        typer.echo(line)
    if out is not None:
        widen = ("; add --prior-from-fit to widen the belief's prior by the fit's spread"
                 if result.covariance is not None else "")
        typer.echo(f"wrote {out} (use it as --physics {out}{widen})")


def summary_lines(result: Calibration, *, drone: str, folds: int) -> list[str]:
    """The table ``calibrate`` prints: constants, errors, baseline verdict, skips."""
    def constant(key: str, value: float) -> str:
        error = result.standard_errors.get(key)
        return f"{key} {value:.6g}" + ("" if error is None else f" ± {error:.2g}")

    consts = ", ".join(constant(key, value) for key, value in result.constants.items())
    n = len(result.flights)
    lines = [f"{result.model.id} fitted on {n} flights ({drone}): {consts}"]
    phases = ", ".join(f"{name} {mape:.1%}" for name, mape in result.phases.items())
    lines.append(f"held-out MAPE ({min(folds, n)}-fold over flights): "
                 f"{result.heldout_mape:.1%}" + (f" (per phase: {phases})" if phases else ""))
    if result.baseline_mape is not None:
        base, fit = result.baseline_mape, result.heldout_mape
        if result.beat_baseline:
            lines.append(f"baseline (the starting constants, unfitted): {base:.1%}; the fit "
                         f"beat it by {100 * (base - fit):.1f} points ({1 - fit / base:.0%} lower)")
        else:
            lines.append(f"baseline (the starting constants, unfitted): {base:.1%}; the fit "
                         f"did NOT beat it ({fit:.1%} held out): prefer the starting constants "
                         "or check the logs")
    if result.prior_spread is not None:
        lines.append(f"predictive spread of the prior's J/m: {result.prior_spread:.2%}")
    v = result.vertical
    if v:
        parts = [f"{name} {v[f'{name}_speed_ms']:.2f} m/s at {v[f'{name}_power_w']:.0f} W"
                 for name in ("climb", "descent") if f"{name}_speed_ms" in v]
        lines.append("measured " + ", ".join(parts) + " (written to the fitted profile)")
    if result.negative_current_rows:
        with_negative = sum(1 for f in result.flights if f["negative_current_rows"])
        lines.append(f"negative current: {result.negative_current_rows:,} rows in "
                     f"{with_negative} flights, integrated as signed")
    if result.skipped:
        count = len(result.skipped)
        lines.append(f"skipped {count} flight{'s' if count != 1 else ''}:")
        lines += [f"  {s['flight']}: {s['reason']}" for s in result.skipped]
    return lines


def register(app: typer.Typer) -> None:
    """Add ``calibrate`` to the command line."""
    app.command("calibrate")(calibrate_command)
