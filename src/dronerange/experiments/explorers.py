"""``dronerange reproduce explorers``: every exploration rule on one Pareto plot, per family.

A *cell* is a strategy on a belief. Each explorer runs on the belief it is meant for
(safe-gp needs the covariances of the ``gp`` belief; the others the paper's), and Frontier
also runs on ``gp`` and on ``continuous``, so that a belief's effect (Frontier on paper
against Frontier on gp) is read apart from a rule's (Frontier against safe-gp, both on gp).

Every cell runs on the same maps and run seeds (a run = map x seed meets the same requests
in every cell: its streams come from (map seed, run seed) alone), on the three map
families (random graphs, grids, the OSM cities at hand), at each alpha, as jobs of the
sweep engine (:func:`~dronerange.experiments.sweep.run_sweep`: store, keys, resume, Dask).
Optimal ignores alpha (it is handed the truth), so it runs at alpha 0 only.

Statistics (docs/experiments.md): a level (a cell's mean success rate or recall after the
last request) has the two-stage bootstrap interval (maps, then seeds within a map;
families weighted equally in the pooled figure); a difference between two cells is paired
run by run and has the cluster-robust interval of :mod:`dronerange.experiments.stats` (maps
as clusters). The section is rendered by :mod:`dronerange.experiments.explorers_md`.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from dronerange.errors import ParameterError

if TYPE_CHECKING:  # pandas is imported when a run starts, not when the CLI does
    import pandas as pd

    from dronerange.experiments.stats import Effect
    from dronerange.experiments.sweep import Executor, Job

# (label, strategy, belief): every explorer on its own belief, Frontier on three beliefs.
CELLS: tuple[tuple[str, str, str], ...] = (
    ("shortest-path", "shortest-path", "paper"),
    ("frontier", "frontier", "paper"),
    ("random", "random", "paper"),
    ("optimal", "optimal", "paper"),
    ("thompson", "thompson", "paper"),
    ("risk-aware", "risk-aware", "paper"),
    ("frontier (gp)", "frontier", "gp"),
    ("safe-gp (gp)", "safe-gp", "gp"),
    ("thompson (gp)", "thompson", "gp"),
    ("frontier (continuous)", "frontier", "continuous"),
)
REFERENCE = "shortest-path"  # every cell's paired difference is taken from it
# (what is compared, cell, against): the belief at a fixed rule, the rule at a fixed belief.
CONTRASTS: tuple[tuple[str, str, str], ...] = (
    ("belief, rule Frontier: gp vs paper", "frontier (gp)", "frontier"),
    ("belief, rule Frontier: continuous vs paper", "frontier (continuous)", "frontier"),
    ("belief, rule Thompson: gp vs paper", "thompson (gp)", "thompson"),
    ("rule, belief gp: safe-gp vs Frontier", "safe-gp (gp)", "frontier (gp)"),
    ("rule, belief gp: Thompson vs Frontier", "thompson (gp)", "frontier (gp)"),
    ("rule, belief paper: Frontier vs ShortestPath", "frontier", "shortest-path"),
)
METRICS = ("success_rate", "recall", "acceptance_rate", "delivery_rate", "precision")
AXES = ("success_rate", "recall")  # the Pareto plane
FAMILIES = ("random", "grid", "city")
POOLED = "pooled"


@dataclass(frozen=True)
class ExplorerProfile:
    """Maps per family x seeds x alphas x requests of one study size."""

    name: str
    random_maps: tuple[str, ...]
    grid_maps: tuple[str, ...]
    cities: tuple[str, ...]
    seeds: tuple[int, ...]
    alphas: tuple[float, ...]
    requests: int
    about: str

    def maps(self, city_specs: Sequence[str] | None = None) -> list[str]:
        """The profile's maps; its cities only where ``city_specs`` (the ones at hand) has them.

        ``city_specs=None`` looks the cities up in the data folder.
        """
        if city_specs is None:
            from dronerange.experiments.profiles import city_maps

            city_specs, _ = city_maps()
        present = set(city_specs)
        return [*self.random_maps, *self.grid_maps, *(c for c in self.cities if c in present)]

    def runs_per_cell(self) -> int:
        """Runs a cell has in each family (maps x seeds)."""
        return min(len(m) for m in (self.random_maps, self.grid_maps, self.cities)
                   if m) * len(self.seeds)


def _synthetic(kind: str, n: int) -> tuple[str, ...]:
    return tuple(f"random:seed={s}" if kind == "random" else f"grid:n=15,seed={s}"
                 for s in range(1, n + 1))


SMALL_CITIES = ("city:berlin", "city:dubai", "city:astana", "city:sydney")  # small first
PROFILES = {
    "smoke": ExplorerProfile("smoke", ("random:n=40,k=4,seed=1", "random:n=40,k=4,seed=2"),
                             ("grid:n=6,seed=1", "grid:n=6,seed=2"), ("city:astana",),
                             (1, 2), (0.0, 0.3), 60, "2 tiny random graphs + 2 tiny grids "
                             "(+ Astana when its file is at hand) x 2 seeds, 60 requests "
                             "(tests)"),
    "medium": ExplorerProfile("medium", _synthetic("random", 3), _synthetic("grid", 3),
                              SMALL_CITIES[:3], tuple(range(1, 8)), (0.0, 0.3), 500,
                              "3 maps a family x 7 seeds = 21 runs a cell and family, alpha "
                              "0 and 0.3, 500 requests"),
    "full": ExplorerProfile("full", _synthetic("random", 4), _synthetic("grid", 4),
                            SMALL_CITIES, (1, 2, 3, 4, 5), (0.0, 0.1, 0.2, 0.3), 2000,
                            "4 maps a family x 5 seeds = 20 runs a cell and family, alpha "
                            "0 to 0.3, 2000 requests"),
}


def explorer_profile(name: str) -> ExplorerProfile:
    """The profile ``name``; an unknown one raises :class:`ParameterError`."""
    try:
        return PROFILES[name]
    except KeyError:
        raise ParameterError(f"unknown explorers profile {name!r}; known: "
                             f"{', '.join(PROFILES)}") from None


def family(spec: str) -> str:
    """The map family of a spec: random, grid or city (an OSM file counts as a city)."""
    kind = spec.split(":", 1)[0]
    return kind if kind in ("random", "grid") else "city"


def explorer_jobs(maps: Sequence[str], seeds: Sequence[int], alphas: Sequence[float],
                  requests: int) -> list[Job]:
    """Every cell x alpha x map x seed (Optimal at alpha 0 only), evaluated at the end."""
    from dronerange.experiments.sweep import job_grid

    jobs: list[Job] = []
    for _, strategy, belief in CELLS:
        cell_alphas = [0.0] if strategy == "optimal" else list(alphas)
        jobs += job_grid(maps=maps, seeds=seeds, strategies=[strategy], beliefs=[belief],
                         alphas=cell_alphas, requests=requests, eval_every=requests)
    return jobs


def final_rows(points: pd.DataFrame) -> pd.DataFrame:
    """One row per run after its last request: rates, the cell's label, the map family."""
    from dronerange.experiments.aggregate import with_rates

    last = with_rates(points[points["requests_done"] == points["requests"]]).copy()
    labels = {(s, b): label for label, s, b in CELLS}
    last["cell"] = [labels[(s, b)] for s, b in zip(last["strategy"], last["belief"],
                                                    strict=True)]
    last["family"] = [family(m) for m in last["map"]]
    return last.reset_index(drop=True)


def run_explorers(profile: ExplorerProfile, out: str | Path, *,
                  maps: Sequence[str] | None = None, executor: Executor | None = None,
                  progress: bool = False) -> tuple[pd.DataFrame, float]:
    """Run (or resume) the profile's jobs in ``out``; their final rows and the wall time.

    The wall time is the study's: every explorers sweep in ``out`` that ran jobs, resumed
    runs summed. ``maps`` replaces the profile's (the cities at hand by default).
    """
    from dronerange.experiments.sweep import ResultStore, run_sweep

    chosen = list(maps) if maps is not None else profile.maps()
    jobs = explorer_jobs(chosen, profile.seeds, profile.alphas, profile.requests)
    result = run_sweep(jobs, out, executor=executor, progress=progress,
                       description="explorers")
    wall = sum(float(e.get("wall_s", 0.0)) for e in ResultStore(out).history()
               if e.get("description") == "explorers" and e.get("ran"))
    return final_rows(result.points), wall


def levels(final: pd.DataFrame) -> pd.DataFrame:
    """Per family (and pooled) x cell x alpha: runs, and each metric's mean and interval.

    The interval is the two-stage bootstrap (maps, then seeds; the pooled row weights
    the families equally): ``M``, ``M_low``, ``M_high`` and ``M_ci`` (half its width).
    """
    import pandas as pd

    from dronerange.experiments.aggregate import summarise

    per_family = summarise(final, ["family", "cell", "alpha"], METRICS, interval="cluster")
    pooled = summarise(final, ["cell", "alpha"], METRICS, interval="cluster")
    pooled.insert(0, "family", POOLED)
    return pd.concat([per_family, pooled], ignore_index=True)


def paired(final: pd.DataFrame, cell: str, against: str, metric: str, alpha: float
           ) -> dict[str, Effect]:
    """``cell - against`` run by run (same map, seed and alpha): per family and pooled.

    Cluster-robust intervals, maps as clusters, families weighted equally
    (:func:`dronerange.experiments.stats.by_family`); Optimal is read at alpha 0 whatever
    ``alpha`` (it ignores alpha).
    """
    from dronerange.experiments.stats import by_family

    def pick(name: str) -> pd.Series:
        at = 0.0 if name == "optimal" else alpha
        rows = final[(final["cell"] == name) & np.isclose(final["alpha"], at)]
        return rows.set_index(["family", "map", "seed"])[metric]

    diff = (pick(cell) - pick(against)).dropna()
    found = by_family(diff.to_numpy(dtype=float),
                      diff.index.get_level_values("map").to_numpy(),
                      diff.index.get_level_values("family").to_numpy())
    return {name: found[name] for name in [*FAMILIES, POOLED] if name in found}


def differences(final: pd.DataFrame) -> pd.DataFrame:
    """Every cell - :data:`REFERENCE` and every :data:`CONTRASTS` row, per family and alpha.

    Columns: ``what``, ``cell``, ``against``, ``alpha``, ``family``, then for each of
    :data:`AXES` its mean difference, half-width (``_ci``) and paired runs (``_runs``).
    """
    import pandas as pd

    pairs = [(f"{cell} - {REFERENCE}", cell, REFERENCE) for cell, _, _ in CELLS
             if cell != REFERENCE]
    pairs += list(CONTRASTS)
    present = set(final["cell"])
    records = []
    for alpha in sorted(final["alpha"].unique()):
        for what, cell, against in pairs:
            if cell not in present or against not in present:
                continue
            effects = {m: paired(final, cell, against, m, alpha) for m in AXES}
            for fam in effects[AXES[0]]:
                record: dict[str, object] = {"what": what, "cell": cell, "against": against,
                                             "alpha": float(alpha), "family": fam}
                for m in AXES:
                    e = effects[m][fam]
                    record[m], record[f"{m}_ci"], record[f"{m}_runs"] = (
                        e.mean, e.half_width(), e.runs)
                records.append(record)
    return pd.DataFrame.from_records(records)


def pareto_front(summary: pd.DataFrame, alpha: float, fam: str = POOLED) -> list[str]:
    """Cells not dominated in (success rate, recall) at ``alpha`` in ``fam`` (no Optimal).

    On the means; highest recall first. Ties keep both.
    """
    at = summary[np.isclose(summary["alpha"], alpha) & (summary["cell"] != "optimal")
                 & (summary["family"] == fam)]
    front = []
    for _, a in at.iterrows():
        dominated = any((b["success_rate"] >= a["success_rate"]) and (b["recall"] >= a["recall"])
                        and ((b["success_rate"] > a["success_rate"]) or (b["recall"] > a["recall"]))
                        for _, b in at.iterrows())
        if not dominated:
            front.append(str(a["cell"]))
    return sorted(front, key=lambda r: -float(at[at["cell"] == r]["recall"].iloc[0]))


__all__ = ["AXES", "CELLS", "CONTRASTS", "FAMILIES", "METRICS", "POOLED", "PROFILES",
           "REFERENCE", "ExplorerProfile", "differences", "explorer_jobs", "explorer_profile",
           "family", "final_rows", "levels", "paired", "pareto_front",
           "run_explorers"]
