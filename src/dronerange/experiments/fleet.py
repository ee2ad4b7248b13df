"""``dronerange reproduce fleet``: how much faster N drones learn a map than one (docs/fleet.md).

The paper's closing conjecture: N drones sharing one belief should explore about
N times faster. The sweep flies the synthetic maps with N = 1, 2, 4, 8, 16
drones at one arrival rate that saturates even the largest fleet (one drone
serves about 20 trips an hour), and with 1, 2 and 4 bases at a fixed total of
drones, and measures the simulated time and the number of landed flights until
edge coverage and recall reach 0.9 (on the run's evaluation panel), mean ±
95% CI over runs (a run = map x seed).

The speed-up in time factors exactly into two measured parts::

    T_1 / T_N  =  (flights per hour, N vs 1)  x  (flights needed, 1 vs N)
               =  throughput ratio            x  flight efficiency

The first falls short of N when drones wait or idle (utilisation), the second
below 1 when the fleet needs more flights: duplicated exploration (shown by the
naive variant, Frontier without ``avoid_in_flight``) and stale beliefs (trips
decided while others' measurements are still in the air; the live-telemetry
variant shortens the lag).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Iterable
from concurrent.futures import ProcessPoolExecutor
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

from dronerange.errors import ParameterError

if TYPE_CHECKING:
    import pandas as pd

TARGET = 0.9
MEASURES = ("coverage", "recall")


@dataclass(frozen=True)
class FleetProfile:
    """The size of one fleet sweep: maps x seeds x settings, horizon and cadence."""

    name: str
    maps: tuple[str, ...]
    seeds: tuple[int, ...]
    drones: tuple[int, ...] = (1, 2, 4, 8, 16)
    bases: tuple[int, ...] = (1, 2, 4)
    total_drones: int = 8
    rate_per_h: float = 600.0
    horizon_h: float = 24.0
    eval_minutes: float = 15.0
    panel_size: int = 8
    max_wait_s: float = 600.0
    variants: tuple[str, ...] = ("coordinated", "naive", "live")

    @property
    def requests(self) -> int:
        """Requests in one run: the rate times the horizon (at least one)."""
        return max(1, round(self.rate_per_h * self.horizon_h))

    @property
    def eval_every(self) -> int:
        """Requests between evaluations: ``eval_minutes`` at the request rate (at least one)."""
        return max(1, round(self.rate_per_h * self.eval_minutes / 60.0))


PROFILES = {
    "smoke": FleetProfile("smoke", ("random:n=60,k=4,seed=1",), (1,), drones=(1, 4),
                          bases=(1, 2), total_drones=4, rate_per_h=120.0, horizon_h=3.0,
                          panel_size=4, variants=("coordinated", "naive")),
    "small": FleetProfile("small", ("random:seed=1", "grid:n=15,seed=1"), (1, 2)),
    "quick": FleetProfile("quick", ("random:seed=1", "random:seed=2", "grid:n=15,seed=1",
                                    "grid:n=15,seed=2"), (1, 2, 3)),
    "paper": FleetProfile("paper", tuple(f"random:seed={s}" for s in range(1, 11))
                          + tuple(f"grid:n=15,seed={s}" for s in range(1, 11)),
                          (1, 2, 3, 4, 5)),
}


@dataclass(frozen=True)
class FleetJob:
    """One run: a map, a seed, drones per base, bases, and the variant."""

    map_spec: str
    seed: int
    drones: int
    bases: int
    variant: str
    sweep: str  # "drones" or "bases"


def jobs(profile: FleetProfile) -> list[FleetJob]:
    """Every run of a profile, in a fixed order."""
    out = []
    for spec in profile.maps:
        for seed in profile.seeds:
            for variant in profile.variants:
                out += [FleetJob(spec, seed, n, 1, variant, "drones") for n in profile.drones]
            for k in profile.bases:
                if profile.total_drones % k:
                    raise ParameterError(f"{profile.total_drones} drones do not split evenly "
                                         f"over {k} bases")
                out.append(FleetJob(spec, seed, profile.total_drones // k, k, "coordinated",
                                    "bases"))
    return out


def first_reach(rows: pd.DataFrame, column: str, end_s: float) -> tuple[float, float]:
    """(simulated hours, landed flights) when ``column`` first reaches TARGET; NaN if never.

    Row ``i``'s metrics describe the belief at the next decision (the last row's,
    after every landing), so that is when the target is reached; the flights are
    those landed by then (landing telemetry) or whose edges were measured.
    """
    import numpy as np

    when = np.append(rows["time_s"].to_numpy()[1:], end_s)
    hit = np.flatnonzero(rows[column].to_numpy() >= TARGET)
    if not len(hit):
        return math.nan, math.nan
    t = float(when[hit[0]])
    landed = int((rows["land_s"].to_numpy() <= t).sum())
    return t / 3600.0, float(landed)


def in_flight_at_decisions(rows: pd.DataFrame) -> float:
    """Mean number of other trips in the air when a trip was decided (the belief's lag)."""
    import numpy as np

    flights = rows[rows["accepted"]]
    dep = flights["depart_s"].to_numpy()
    land = flights["land_s"].to_numpy()
    if not len(dep):
        return 0.0
    order = np.sort(land)
    landed = np.searchsorted(order, dep, side="right")
    started = np.arange(len(dep))  # departures are in time order
    return float(np.mean(started - landed))


def run_job(job: FleetJob, profile: FleetProfile) -> dict[str, Any]:
    """Simulate one run and measure it."""
    from dronerange.maps import load_world
    from dronerange.sim import FleetSettings, SimulationSettings, simulate_fleet
    from dronerange.strategies import make_strategy

    world = load_world(job.map_spec)
    settings = SimulationSettings(strategy="frontier", requests=profile.requests, seed=job.seed,
                                  eval_every=profile.eval_every, panel_size=profile.panel_size)
    fleet = FleetSettings(drones=job.drones, rate_per_h=profile.rate_per_h,
                          max_wait_s=profile.max_wait_s, bases=job.bases,
                          live_telemetry=job.variant == "live")
    strategy = make_strategy("frontier", avoid_in_flight=False if job.variant == "naive"
                             else None)
    started = time.perf_counter()
    result = simulate_fleet(world, settings, fleet, strategy=strategy)
    rows, s = result.rows, result.summary
    end_s = s["sim_time_h"] * 3600.0
    out: dict[str, Any] = {**asdict(job), "total_drones": job.drones * job.bases,
                           "flights": int(rows["accepted"].sum()),
                           "sim_time_h": s["sim_time_h"], "utilisation": s["utilisation"],
                           "dropped_rate": s["dropped_rate"], "wait_p95_s": s["wait_p95_s"],
                           "in_flight": in_flight_at_decisions(rows),
                           "final_coverage": s["edge_coverage"], "final_recall": s["recall"],
                           "run_time_s": time.perf_counter() - started}
    for measure, column in zip(MEASURES, ("edge_coverage", "recall"), strict=True):
        hours, flights = first_reach(rows, column, end_s)
        out[f"{measure}_h"], out[f"{measure}_flights"] = hours, flights
    return out


def run_sweep(profile: FleetProfile, *, workers: int = 1,
              on_done: Any = None) -> pd.DataFrame:
    """Every run of the profile (in ``workers`` processes); one row per run."""
    import pandas as pd

    todo = jobs(profile)
    results: list[dict[str, Any]] = []
    if workers <= 1:
        for job in todo:
            results.append(run_job(job, profile))
            if on_done is not None:
                on_done(1)
    else:
        with ProcessPoolExecutor(workers) as pool:
            for res in pool.map(run_job, todo, [profile] * len(todo)):
                results.append(res)
                if on_done is not None:
                    on_done(1)
    return pd.DataFrame(results)


def _ci(values: Iterable[float]) -> tuple[float, float, int]:
    """Mean, 95% Student-t half-width and count of the finite values (``mean_ci``)."""
    import numpy as np

    from dronerange.experiments.aggregate import mean_ci

    ci = mean_ci(np.array(list(values), dtype=float))
    return ci.mean, ci.half_width, ci.n


def speedup_summary(runs: pd.DataFrame) -> pd.DataFrame:
    """Per (sweep, variant, drones, bases): means ± CIs and the speed-up decomposition.

    Ratios are per run against the same map and seed's one-drone coordinated run,
    then averaged, so maps of different sizes weigh alike.
    """
    import pandas as pd

    base = runs[(runs["sweep"] == "drones") & (runs["variant"] == "coordinated")
                & (runs["drones"] == 1)].set_index(["map_spec", "seed"])
    out = []
    for key, group in runs.groupby(["sweep", "variant", "drones", "bases"], sort=True):
        row: dict[str, Any] = dict(zip(("sweep", "variant", "drones", "bases"), key,
                                       strict=True))
        row["runs"] = len(group)
        for measure in MEASURES:
            ref = base.reindex(pd.MultiIndex.from_frame(group[["map_spec", "seed"]]))
            t1 = ref[f"{measure}_h"].to_numpy()
            f1 = ref[f"{measure}_flights"].to_numpy()
            tn = group[f"{measure}_h"].to_numpy()
            fn = group[f"{measure}_flights"].to_numpy()
            for name, values in ((f"{measure}_h", tn), (f"{measure}_flights", fn),
                                 (f"{measure}_speedup", t1 / tn),
                                 (f"{measure}_efficiency", f1 / fn),
                                 (f"{measure}_throughput", (fn / tn) / (f1 / t1))):
                mean, half, n = _ci(values)
                row[name], row[f"{name}_ci"] = mean, half
            row[f"{measure}_reached"] = n
        for name in ("utilisation", "dropped_rate", "wait_p95_s", "in_flight"):
            row[name] = float(group[name].mean())
        out.append(row)
    return pd.DataFrame(out)


def _pm(mean: Any, half: Any, digits: int = 2) -> str:
    """``mean ± half`` (half NaN: the mean alone; mean NaN: a dash)."""
    mean, half = float(mean), float(half)
    if not math.isfinite(mean):
        return "—"
    if not math.isfinite(half):
        return f"{mean:.{digits}f}"
    return f"{mean:.{digits}f} ± {half:.{digits}f}"


def figure(summary: pd.DataFrame, path: Path) -> None:
    """Speed-up in simulated time against ideal N x; and bases at fixed total drones."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (left, right) = plt.subplots(1, 2, figsize=(10, 4.2))
    drones = summary[summary["sweep"] == "drones"]
    ns = sorted(drones["drones"].unique())
    left.plot(ns, ns, "k--", label="ideal N x")
    styles = {"coordinated": "o-", "naive": "s:", "live": "^-."}
    for variant, group in drones.groupby("variant"):
        group = group.sort_values("drones")
        for measure, colour in (("coverage", "#0072B2"), ("recall", "#D55E00")):
            left.errorbar(group["drones"], group[f"{measure}_speedup"],
                          yerr=group[f"{measure}_speedup_ci"].fillna(0.0),
                          fmt=styles.get(str(variant), "o-"), color=colour, capsize=3,
                          label=f"{measure} 0.9, {variant}")
    left.set_xscale("log", base=2)
    left.set_yscale("log", base=2)
    left.set_xticks(ns, [str(n) for n in ns])
    left.set_ylim(0.5, 2 * max(ns))  # error bars below 0 (log axis) end at the frame
    left.set_xlabel("drones N (one base)")
    left.set_ylabel("speed-up in simulated time, T(1) / T(N)")
    left.legend(fontsize=7)
    left.grid(alpha=0.3)
    bases = summary[summary["sweep"] == "bases"].sort_values("bases")
    for measure, colour in (("coverage", "#0072B2"), ("recall", "#D55E00")):
        right.errorbar(bases["bases"], bases[f"{measure}_h"],
                       yerr=bases[f"{measure}_h_ci"].fillna(0.0), fmt="o-", color=colour,
                       capsize=3, label=f"time to {measure} 0.9")
    right.set_xlabel("bases K (fixed total of drones)")
    right.set_ylabel("simulated hours")
    right.set_xticks(sorted(bases["bases"].unique()))
    right.legend(fontsize=8)
    right.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def section(summary: pd.DataFrame, profile: FleetProfile, *, figure_name: str,
            command: str) -> str:
    """The markdown section: tables, the figure, and what explains the gap."""
    p = profile
    lines = [
        f"## Fleet speed-up (profile `{p.name}`)", "",
        f"Made by `{command}`: Frontier on {len(p.maps)} map(s) ({', '.join(p.maps)}) x "
        f"seeds {', '.join(map(str, p.seeds))}; Poisson arrivals at {p.rate_per_h:g} requests "
        f"per hour for {p.horizon_h:g} simulated hours ({p.requests} requests), a request "
        f"waits at most {p.max_wait_s:g} s; evaluation every {p.eval_minutes:g} simulated "
        f"minutes on a panel of {p.panel_size} configurations. Times are simulated hours "
        f"until edge coverage (recall) first reaches {TARGET}, flights are those landed by "
        f"then; mean ± 95% CI over runs (Student t), ratios per run against the same run's "
        f"one drone. Speed-up = throughput ratio x flight efficiency (exactly).", "",
        f"![fleet speed-up]({figure_name})", "",
        "| variant | N | runs | hours to cov. 0.9 | flights to cov. 0.9 | speed-up (cov.) | "
        "throughput x | flight eff. | hours to recall 0.9 | speed-up (recall) | "
        "utilisation | in flight at decision | dropped |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    drones = summary[summary["sweep"] == "drones"].sort_values(["variant", "drones"])
    for r in drones.itertuples():
        lines.append(
            f"| {r.variant} | {r.drones} | {r.runs} | {_pm(r.coverage_h, r.coverage_h_ci)} | "
            f"{_pm(r.coverage_flights, r.coverage_flights_ci, 0)} | "
            f"{_pm(r.coverage_speedup, r.coverage_speedup_ci)} | "
            f"{_pm(r.coverage_throughput, r.coverage_throughput_ci)} | "
            f"{_pm(r.coverage_efficiency, r.coverage_efficiency_ci)} | "
            f"{_pm(r.recall_h, r.recall_h_ci)} | {_pm(r.recall_speedup, r.recall_speedup_ci)} | "
            f"{r.utilisation:.2f} | {r.in_flight:.1f} | {r.dropped_rate:.2f} |")
    bases = summary[summary["sweep"] == "bases"].sort_values("bases")
    if len(bases):
        lines += ["", f"Bases at a fixed total of {p.total_drones} drones (coordinated, "
                      "landing telemetry; metrics on the union of the bases' sets):", "",
                  "| bases K | drones per base | hours to cov. 0.9 | flights to cov. 0.9 | "
                  "hours to recall 0.9 | utilisation |",
                  "|---|---|---|---|---|---|"]
        for r in bases.itertuples():
            lines.append(f"| {r.bases} | {r.drones} | {_pm(r.coverage_h, r.coverage_h_ci)} | "
                         f"{_pm(r.coverage_flights, r.coverage_flights_ci, 0)} | "
                         f"{_pm(r.recall_h, r.recall_h_ci)} | {r.utilisation:.2f} |")
    lines += ["", *_gap_text(drones, p), *_bases_text(bases)]
    return "\n".join(lines) + "\n"


def _row(table: pd.DataFrame, variant: str, n: int) -> dict[Any, Any] | None:
    hit = table[(table["variant"] == variant) & (table["drones"] == n)]
    return None if hit.empty else hit.iloc[0].to_dict()


def _gap_text(drones: pd.DataFrame, profile: FleetProfile) -> list[str]:
    """What the numbers say about the gap to N x (every sentence from the measured values)."""
    ns = sorted(int(n) for n in drones.loc[drones["variant"] == "coordinated", "drones"])
    if len(ns) < 2:
        return []
    n = ns[-1]
    top, one = _row(drones, "coordinated", n), _row(drones, "coordinated", 1)
    if top is None or one is None:
        return []
    eff = float(top["coverage_efficiency"])
    flights = top["coverage_flights"]
    out = ["### Why not N x", "",
           f"At N = {n} the fleet reaches coverage 0.9 "
           f"{_pm(top['coverage_speedup'], top['coverage_speedup_ci'])}x sooner than one "
           f"drone (ideal {n}x) = {_pm(top['coverage_throughput'], math.nan)}x the landed "
           f"flights per hour x a flight efficiency of {_pm(eff, top['coverage_efficiency_ci'])}"
           f" (it needs {_pm(flights, top['coverage_flights_ci'], 0)} flights against "
           f"{_pm(one['coverage_flights'], one['coverage_flights_ci'], 0)}).", ""]
    gap = n - float(top["coverage_throughput"])
    if float(top["utilisation"]) >= 0.98:
        out.append(
            f"* **Waiting.** At {profile.rate_per_h:g} requests an hour every fleet is busy "
            f"all the time (utilisation {top['utilisation']:.2f} at N = {n}), so drones do "
            f"not idle once airborne; the throughput falls {gap:.2f} short of {n}x because "
            f"requests arrive one every {3600 / profile.rate_per_h:.0f} s, so the last of "
            f"{n} drones takes off only after about {n * 3600 / profile.rate_per_h:.0f} s, "
            f"and because the {top['in_flight']:.1f} trips in the air when the target is "
            "reached have cost time but are not yet landed flights. A rate below the fleet's "
            "capacity would add idle drones (utilisation < 1) to this term.")
    else:
        out.append(
            f"* **Waiting and idling.** Utilisation falls from {one['utilisation']:.2f} "
            f"(one drone) to {top['utilisation']:.2f} at N = {n}: {profile.rate_per_h:g} "
            "requests an hour cannot keep the fleet busy (rejected requests cost no flight), "
            f"so the throughput is {_pm(top['coverage_throughput'], math.nan)}x, not {n}x.")
    live = _row(drones, "live", n)
    lag = (f"* **Stale beliefs.** A trip is decided while {top['in_flight']:.1f} other trips "
           f"are in the air on average (N = {n}); their measurements are not in the belief "
           f"yet, so the fleet needs {_pm(1 / eff if eff else math.nan, math.nan)}x the "
           "flights of one drone.")
    if live is not None:
        lag += (f" Telemetry edge by edge (the `live` variant) needs "
                f"{_pm(live['coverage_flights'], live['coverage_flights_ci'], 0)} flights "
                f"(speed-up {_pm(live['coverage_speedup'], live['coverage_speedup_ci'])}x).")
    out.append(lag)
    pairs = [(m, _row(drones, "naive", m), _row(drones, "coordinated", m)) for m in ns[1:]]
    told = [f"N = {m}: {_pm(nv['coverage_flights'], nv['coverage_flights_ci'], 0)} naive vs "
            f"{_pm(co['coverage_flights'], co['coverage_flights_ci'], 0)}"
            for m, nv, co in pairs if nv is not None and co is not None]
    if told:
        out.append("* **Duplicated exploration.** Frontier without the in-flight rule (naive "
                   "concurrent exploration, Dimakopoulou & Van Roy, ICML 2018) needs, to "
                   f"coverage 0.9, {'; '.join(told)} flights. Where the intervals overlap the "
                   "difference is within the run-to-run spread of this profile.")
    return out


def _bases_text(bases: pd.DataFrame) -> list[str]:
    """The bases sweep in one paragraph, from the measured values."""
    if len(bases) < 2:
        return []
    rows = bases.sort_values("bases").to_dict("records")
    first, last = rows[0], rows[-1]
    text = (f"With {last['bases']} bases instead of {first['bases']} at the same total of "
            f"drones, coverage 0.9 takes {_pm(last['coverage_h'], math.nan)} h and "
            f"{_pm(last['coverage_flights'], math.nan, 0)} flights (against "
            f"{_pm(first['coverage_h'], math.nan)} h and "
            f"{_pm(first['coverage_flights'], math.nan, 0)}), recall 0.9 "
            f"{_pm(last['recall_h'], math.nan)} h (against {_pm(first['recall_h'], math.nan)} h).")
    if last["coverage_flights"] > first["coverage_flights"] and last["recall_h"] < first[
            "recall_h"]:
        text += (" The union of what several bases reach is larger than one base's, so "
                 "covering 0.9 of its optimal edges is a larger target, while recall (a share "
                 "of destinations) comes sooner: each base learns its own neighbourhood.")
    return ["", text]


def write_fleet(folder: Path, profile: str, *, workers: int = 1,
                on_done: Callable[[int], None] | None = None) -> pd.DataFrame:
    """Run the fleet study of a named profile into ``folder``; its runs.

    Writes ``fleet_runs.csv``, ``fleet_summary.csv``, ``fleet.png`` and ``fleet.md``.
    """
    chosen = PROFILES[profile]
    folder.mkdir(parents=True, exist_ok=True)
    runs = run_sweep(chosen, workers=workers, on_done=on_done)
    runs.to_csv(folder / "fleet_runs.csv", index=False)
    summary = speedup_summary(runs)
    summary.to_csv(folder / "fleet_summary.csv", index=False)
    figure(summary, folder / "fleet.png")
    command = f"dronerange reproduce fleet --profile {profile}"
    text = section(summary, chosen, figure_name="fleet.png", command=command)
    (folder / "fleet.md").write_text(text)
    return runs


def profile_with(name: str, **changes: Any) -> FleetProfile:
    """A named profile with fields replaced (tests, quick looks)."""
    return replace(PROFILES[name], **changes)


__all__ = ["PROFILES", "FleetJob", "FleetProfile", "figure", "first_reach", "jobs",
           "profile_with", "run_job", "run_sweep", "section", "speedup_summary", "write_fleet"]
