"""``reproduce sensitivity``: what moves the levels of Table I.

The paper leaves several choices open. Each is a :class:`Setting` here: a documented,
non-default change to the map spec (a map key) and/or the belief (a registered variant
of the ``paper`` belief with other keyword options). Every setting runs ShortestPath and
Frontier at alpha 0 and 0.3 on the same maps x seeds as the baseline (today's defaults),
so each level is read as a paired difference (setting - baseline, 95% cluster-robust
interval, maps as clusters) beside Table I's number; the paper's claims are tested under
each setting with the same tests as the report (:mod:`dronerange.experiments.report._claims`),
with Holm's correction over the whole grid.

Jobs go through the sweep machinery (:func:`~dronerange.experiments.sweep.run_sweep`):
one file per finished job under ``--out``, so a killed study resumes where it stopped.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, fields
from pathlib import Path
from typing import TYPE_CHECKING, Any, Self

import numpy as np

from dronerange import constants as k
from dronerange.belief import BELIEF_REGISTRY, register_belief
from dronerange.belief.paper import PaperBelief
from dronerange.errors import ParameterError
from dronerange.experiments.aggregate import with_rates
from dronerange.experiments.profiles import SYNTHETIC_MAPS, first_of_each_kind
from dronerange.experiments.sweep import Job, format_seconds, machine
from dronerange.experiments.table import PAPER_TABLE, alpha_label
from dronerange.maps import normalise_spec, parse_spec

if TYPE_CHECKING:
    import pandas as pd

    from dronerange.experiments.report._claims import Claim
    from dronerange.sim import FleetSettings

ALPHAS = (0.0, 0.3)
STRATEGIES = ("shortest-path", "frontier")
METRICS = ("acceptance_rate", "success_rate", "recall", "precision")
PAPER_INDEX = {"acceptance_rate": 0, "success_rate": 1, "delivery_rate": 2, "recall": 3,
               "precision": 4}
SECTION_TITLE = "## Sensitivity: what moves the levels"

# Belief variants: the paper belief with one keyword option changed (id -> kwargs, summary).
BELIEF_VARIANTS: dict[str, tuple[dict[str, float], str]] = {
    "paper-sigma0.5": ({"sigma_scale": 0.5}, "sensitivity: the paper belief with the sigma "
                       "of unknown edges halved (understated)"),
    "paper-c1-0.5": ({"c1": 0.5}, "sensitivity: the paper belief with C1 = 0.5 (blend "
                     "weight at a flown edge; default 0.9)"),
    "paper-c2-0.05": ({"c2": 0.05}, "sensitivity: the paper belief with C2 = 0.05 per m "
                      "(the blend fades 5x faster with distance; default 0.01)"),
}


def ensure_variants() -> None:
    """Register :data:`BELIEF_VARIANTS` (once per process; only where a study runs).

    They are not registered on import, so the package's belief list stays the public one;
    :class:`StudyJob` calls this wherever one is built or unpickled (sweep workers too).
    """
    for id, (kwargs, summary) in BELIEF_VARIANTS.items():
        if id not in BELIEF_REGISTRY:
            register_belief(PaperBelief, id=id, kwargs=kwargs, summary=summary)
    if "literal" not in BELIEF_REGISTRY:
        register_belief("dronerange.belief.literal:LiteralBelief", id="literal",
                        summary="sensitivity: the paper's eq. 5 read literally, a linear "
                        "regression of joules on (1, l, s, d, L, theta)")


class StudyJob(Job):
    """A sweep :class:`Job` whose belief may be one of :data:`BELIEF_VARIANTS`.

    Same fields and the same key as a :class:`Job` (a baseline run's file is shared
    with the report's); building or unpickling one registers the variants first.
    """

    def __post_init__(self) -> None:
        """Register the variants, then validate as a :class:`Job` does."""
        ensure_variants()
        super().__post_init__()

    @classmethod
    def of(cls, map_spec: str, seed: int, *, fleet: FleetSettings | None = None,
           **settings: Any) -> Self:
        """Register the variants (the settings check the belief), then as :meth:`Job.of`."""
        ensure_variants()
        return super().of(map_spec, seed, fleet=fleet, **settings)

    def __reduce__(self) -> tuple[type[StudyJob], tuple[object, ...]]:
        """Rebuilt through ``__init__`` in a worker, so the variants are registered there."""
        return (StudyJob, tuple(getattr(self, f.name) for f in fields(self)))


def _with_keys(keys: str) -> Callable[[str], str | None]:
    def change(spec: str) -> str | None:
        return normalise_spec(f"{spec},{keys}")
    return change


def _small_grid(n: int) -> Callable[[str], str | None]:
    def change(spec: str) -> str | None:
        kind, params = parse_spec(spec)
        if kind != "grid":
            return None  # the setting is about grids: random maps are left out
        return normalise_spec(f"grid:n={n},seed={params['seed']}")
    return change


@dataclass(frozen=True)
class Setting:
    """One open choice of the paper, as a non-default setting.

    ``change`` maps a baseline spec to the setting's spec (``None``: this map is not part
    of the setting); ``belief`` is the belief id the setting's runs use.
    """

    id: str
    about: str
    change: Callable[[str], str | None] | None = None
    belief: str = "paper"

    def spec(self, baseline: str) -> str | None:
        """The setting's spec for a baseline map (``None`` when the map is left out)."""
        return normalise_spec(baseline) if self.change is None else self.change(baseline)


SETTINGS: tuple[Setting, ...] = (
    Setting("baseline", "today's defaults: eq. 3 with E_c = 0, the paper belief, sigma as "
            "learned, C1 = 0.9, C2 = 0.01 /m, no measurement noise"),
    Setting("structure-200J", "E_c = 200 J per structure: every edge at a building (shelter "
            "h_e > 0) pays 200 J more on both legs, one extra sub-edge (the paper's "
            "\"replacing the edge with multiple edges\", near its line 291; map key "
            "structure_j=200)", _with_keys("structure_j=200")),
    Setting("literal-basis", "the paper's eq. 5 read literally: a linear regression of "
            "joules on (1, l, s, d, L, theta) instead of per-metre energy on eq. 3's terms "
            "(belief id literal, belief/literal.py)", belief="literal"),
    Setting("structure-200J+literal", "the two together, as measured in issue 14: E_c = "
            "200 J at buildings and the literal basis", _with_keys("structure_j=200"),
            belief="literal"),
    Setting("sigma-x0.5", "the sigma of unknown edges halved, prior and regression (belief "
            "option sigma_scale=0.5; belief id paper-sigma0.5)", belief="paper-sigma0.5"),
    Setting("c1-0.5", "C1 = 0.5: a flown edge's neighbours lean less on the regression "
            "(belief option c1=0.5)", belief="paper-c1-0.5"),
    Setting("c2-0.05", "C2 = 0.05 /m: the regression's weight fades within ~50 m of a flown "
            "edge instead of ~250 m (belief option c2=0.05)", belief="paper-c2-0.05"),
    Setting("small-grid-n8", "grids of 8 x 8 nodes instead of 15 x 15 (grid maps only; "
            "random maps left out)", _small_grid(8)),
    Setting("noise-0.1", "measurement noise: each flight's energy times a log-normal factor "
            "of sd 0.1 (map key noise=0.1, docs/physics.md)", _with_keys("noise=0.1")),
    Setting("liu", "the energy model of Liu et al. (the M100's constants) instead of eq. 3, "
            "the budget still calibrated to reach about 60% of destinations (map key "
            "physics=liu, docs/physics.md)", _with_keys("physics=liu")),
    Setting("liu-m100", "the energy model of Liu et al. with the DJI M100's real battery "
            "and take-off/landing instead of eq. 3 with a calibrated budget (map keys "
            "physics=liu,drone=m100, docs/physics.md)", _with_keys("physics=liu,drone=m100")),
)
# The open choices not built as a setting, and why (printed in the section).
NOT_BUILT: dict[str, str] = {}


@dataclass(frozen=True)
class StudyProfile:
    """Maps x seeds x requests of one study size."""

    name: str
    maps_per_kind: int | None
    seeds: tuple[int, ...]
    requests: int
    eval_every: int
    panel_size: int
    about: str

    def maps(self) -> list[str]:
        """The baseline maps: the first ``maps_per_kind`` random graphs and grids."""
        return first_of_each_kind(SYNTHETIC_MAPS, self.maps_per_kind)


STUDY_PROFILES = {
    "smoke": StudyProfile("smoke", 1, (1, 2), 100, 50, 4, "1 random graph + 1 grid x 2 "
                          "seeds, 100 requests (tests)"),
    "quick": StudyProfile("quick", 2, (1, 2, 3), 1000, 250, 8, "2 random graphs + 2 grids x "
                          "3 seeds, 1000 requests (about 5 min of CPU; 19 min wall on 2 "
                          "shared cores at load 7-12)"),
    "paper": StudyProfile("paper", None, tuple(range(1, 11)), 2000, 250, 8, "10 random "
                          "graphs + 10 grids x 10 seeds, Table I's 2000 requests"),
}


def study_profile(name: str) -> StudyProfile:
    """The study profile ``name``; an unknown one raises :class:`ParameterError`."""
    try:
        return STUDY_PROFILES[name]
    except KeyError:
        raise ParameterError(f"unknown sensitivity profile {name!r}; known: "
                             f"{', '.join(STUDY_PROFILES)}") from None


def select_settings(ids: str | None) -> tuple[Setting, ...]:
    """The settings named in ``ids`` (comma-separated; the baseline always comes first)."""
    if not ids:
        return SETTINGS
    known = {s.id: s for s in SETTINGS}
    wanted = [i.strip() for i in ids.split(",") if i.strip()]
    bad = [i for i in wanted if i not in known]
    if bad:
        raise ParameterError(f"ids: unknown {', '.join(bad)}; known: "
                             f"{', '.join(known)}")
    return (known["baseline"], *(known[i] for i in wanted if i != "baseline"))


def study_jobs(profile: StudyProfile, settings: Sequence[Setting]
               ) -> dict[str, list[StudyJob]]:
    """Every setting's jobs: maps x seeds x ShortestPath/Frontier x alpha 0 and 0.3."""
    jobs: dict[str, list[StudyJob]] = {}
    for setting in settings:
        specs = [s for s in (setting.spec(m) for m in profile.maps()) if s is not None]
        jobs[setting.id] = [
            StudyJob.of(spec, seed, strategy=st, belief=setting.belief,
                        requests=profile.requests, alpha=a, eval_every=profile.eval_every,
                        panel_size=profile.panel_size)
            for spec in specs for seed in profile.seeds for st in STRATEGIES for a in ALPHAS]
    return jobs


def final_rows(points: pd.DataFrame, setting: str) -> pd.DataFrame:
    """The state after each run's last request, with rates and the pairing keys.

    ``kind`` (the map kind) and ``map_seed`` pair a setting's run with the baseline's;
    ``belief`` is set to ``paper`` so the report's checks read every setting alike.
    """
    last = with_rates(points[points["requests_done"] == points["requests"]]).copy()
    last["kind"] = [m.split(":", 1)[0] for m in last["map"]]
    last["setting"] = setting
    last["belief"] = "paper"
    return last


def paired_difference(final: pd.DataFrame, setting: str, metric: str, strategy: str,
                      alpha: float, baseline: str = "baseline") -> tuple[float, float, int]:
    """Mean and 95% half-width of setting - baseline over the runs both have.

    Cluster-robust (maps as clusters), pooled over the map kinds with equal weights
    (:mod:`dronerange.experiments.stats`); ``n`` counts the paired runs.
    """
    from dronerange.experiments.stats import by_family

    keys = ["kind", "map_seed", "seed"]

    def pick(name: str) -> pd.Series:
        rows = final[(final["setting"] == name) & (final["strategy"] == strategy)
                     & np.isclose(final["alpha"], alpha)]
        return rows.set_index(keys)[metric]

    diff = (pick(setting) - pick(baseline)).dropna()
    kinds = list(diff.index.get_level_values("kind").astype(str))
    maps = [f"{kind}:{m}" for kind, m in zip(kinds, diff.index.get_level_values("map_seed"),
                                             strict=True)]
    e = by_family(diff.to_numpy(dtype=float), maps, kinds)["pooled"]
    return e.mean, e.half_width(), e.runs


def claims_under(final: pd.DataFrame, setting: str) -> list[Claim]:
    """The report's claims (figure claims at alpha 0, the alpha trends) under one setting."""
    from dronerange.experiments.report._claims import all_claims

    rows = final[final["setting"] == setting]
    if rows.empty:
        return []
    requests = int(rows["requests"].iloc[0])
    return all_claims(rows, "paper", figure_requests=requests, table_requests=requests,
                      speed=False)


def _cell(mean: float, half: float) -> str:
    from dronerange.experiments.stats import format_effect

    return format_effect(mean, half)


def section_md(final: pd.DataFrame, settings: Sequence[Setting], *, profile: StudyProfile,
               wall_s: float | None = None, figure: str | None = None,
               command: str = "", notes: Sequence[str] = ()) -> str:
    """The Markdown section: settings, paired differences beside Table I, claims.

    ``notes``: sentences appended to the header (how the run went, e.g. an interruption).
    """
    command = command or f"dronerange reproduce sensitivity --profile {profile.name}"
    out = [SECTION_TITLE, "",
           f"Generated by `{command}`"
           f" on {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}. Profile "
           f"**{profile.name}**: {profile.about}; evaluated every {profile.eval_every} "
           f"requests on a panel of {profile.panel_size} configurations; phi {k.PHI}, beta "
           f"{k.BETA}."
           + (f" This is the {profile.name} profile: few runs, so small differences are "
              "not resolved; `--profile paper` is the full study."
              if profile.name != "paper" else "")
           + (f" Wall time of the study {format_seconds(wall_s)} (its sweeps, resumed runs "
              f"summed) on {machine()}." if wall_s else "")
           + "".join(f" {n}" for n in notes), "",
           "Settings (each changes one of the paper's open choices; everything else is the "
           "baseline):", ""]
    out += [f"* `{s.id}`: {s.about}." for s in settings]
    out += [f"* *{name}*: {why}." for name, why in NOT_BUILT.items()]
    out += ["", "Levels after the last request (mean over runs) and the paired difference "
            "setting - baseline over the runs both have (same map seed and run seed; mean ± "
            "95% cluster-robust half-width, maps as clusters, map kinds weighted equally); "
            "Table I's number in brackets.", ""]
    header = "| setting | strategy | alpha | runs | " + " | ".join(
        m.replace("_rate", "").replace("_", " ") for m in METRICS) + " |"
    out += [header, "|---|---|---:|---:|" + "---|" * len(METRICS)]
    for s in settings:
        rows = final[final["setting"] == s.id]
        for strategy in STRATEGIES:
            for alpha in ALPHAS:
                sel = rows[(rows["strategy"] == strategy) & np.isclose(rows["alpha"], alpha)]
                if sel.empty:
                    continue
                paper = PAPER_TABLE[strategy][alpha]
                cells = []
                for metric in METRICS:
                    level = float(sel[metric].mean())
                    text = f"{level:.3f}"
                    if s.id != "baseline":
                        m, h, _ = paired_difference(final, s.id, metric, strategy, alpha)
                        text += f" ({_cell(m, h)})"
                    cells.append(f"{text} [{paper[PAPER_INDEX[metric]]:.3f}]")
                out.append(f"| `{s.id}` | {strategy} | {alpha_label(alpha)} | {len(sel)} | "
                           + " | ".join(cells) + " |")
    if figure:
        out += ["", f"![paired differences per setting]({figure})"]
    out += ["", *claims_md(final, settings)]
    return "\n".join(out) + "\n"


def claims_md(final: pd.DataFrame, settings: Sequence[Setting]) -> list[str]:
    """Which of the paper's claims hold under which setting, before and after Holm.

    One test per claim and setting (pooled over the map families, weighted equally);
    Holm's correction runs over every test of the grid.
    """
    from dronerange.experiments.report._claims import LEVEL, POOLED
    from dronerange.experiments.stats import holm

    found = {s.id: {c.claim: c for c in claims_under(final, s.id)} for s in settings}
    names = list(dict.fromkeys(name for v in found.values() for name in v))
    cells = [(sid, name) for sid, v in found.items() for name in v
             if POOLED in v[name].verdicts and v[name].verdicts[POOLED].testable]
    adjusted = dict(zip(cells, holm([found[sid][n].verdicts[POOLED].p for sid, n in cells]),
                        strict=True))
    before = sum(found[sid][n].verdicts[POOLED].p < LEVEL for sid, n in cells)
    after = sum(adjusted[c] < LEVEL for c in cells)
    out = ["Which of the paper's claims hold under which setting (the report's tests on "
           "these runs, pooled over the map families with equal weights; alpha trends from "
           f"the smallest to the largest alpha studied). {len(cells)} tests: {before} hold "
           f"before Holm's correction over the whole grid, {after} after it; a cell reads "
           "\"holds\", \"holds; no after Holm\" or \"no\".", "",
           "| claim | " + " | ".join(f"`{s.id}`" for s in settings) + " |",
           "|---|" + "---|" * len(settings)]
    none: list[tuple[str, list[str]]] = []
    some: list[tuple[str, list[str]]] = []
    for name in names:
        marks: list[tuple[bool, bool] | None] = []
        for s in settings:
            claim = found[s.id].get(name)
            if claim is None or (s.id, name) not in adjusted:
                marks.append(None)
                continue
            raw = claim.verdicts[POOLED].p < LEVEL
            marks.append((bool(raw), bool(adjusted[(s.id, name)] < LEVEL)))
        out.append(f"| {name} | " + " | ".join(
            "—" if m is None else ("holds" if all(m) else "holds; no after Holm" if m[0]
                                   else "no") for m in marks) + " |")
        held = [s.id for s, m in zip(settings, marks, strict=True) if m and m[1]]
        (some if held else none).append((name, held))
    every = [c for c, h in some if len(h) == len(settings)]
    out += ["", "After the correction:", "",
            "**Under every setting:** " + ("; ".join(every) or "none") + ".",
            "", "**Under no setting:** " + ("; ".join(c for c, _ in none) or "none") + ".",
            "", "**Only under some settings:** " + ("; ".join(
                f"{c} ({', '.join(h)})" for c, h in some if len(h) < len(settings))
                or "none") + "."]
    return out


def draw_figure(final: pd.DataFrame, settings: Sequence[Setting], path: Path) -> Path:
    """Paired differences (setting - baseline) with 95% CIs, one panel per metric."""
    import matplotlib
    import matplotlib.ticker

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    others = [s for s in settings if s.id != "baseline"]
    colours = {"shortest-path": "#0072B2", "frontier": "#E69F00"}
    fig, axes = plt.subplots(1, len(METRICS), figsize=(3.2 * len(METRICS), 0.45 * len(others)
                                                       + 1.6), sharey=True, squeeze=False)
    y = np.arange(len(others))
    for ax, metric in zip(axes[0], METRICS, strict=True):
        for i, strategy in enumerate(STRATEGIES):
            stats = [paired_difference(final, s.id, metric, strategy, 0.0) for s in others]
            ax.errorbar([m for m, _, _ in stats], y + (i - 0.5) * 0.3,
                        xerr=[0 if not np.isfinite(h) else h for _, h, _ in stats], fmt="o",
                        color=colours[strategy], label=strategy, capsize=2)
        ax.axvline(0, color="0.5", lw=0.8)
        ax.set_title(metric.replace("_rate", "").replace("_", " ") + ", alpha 0")
        ax.set_xlabel("setting - baseline")
    for ax in axes[0]:
        ax.xaxis.set_major_locator(matplotlib.ticker.MaxNLocator(4))
    axes[0][0].set_yticks(y, [s.id for s in others])
    axes[0][0].invert_yaxis()
    handles, labels = axes[0][0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="lower center", ncol=2, fontsize="small")
    fig.tight_layout(rect=(0, 0.06, 1, 1))
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def run_study(profile: StudyProfile, settings: Sequence[Setting], out: Path, *,
              workers: int | None = None, progress: bool = True
              ) -> tuple[pd.DataFrame, float]:
    """Run (or resume) every setting's jobs in ``out``; their final rows and the wall time.

    The wall time is the study's: every sensitivity sweep in ``out`` that ran jobs,
    resumed runs summed (a rerun that reuses every job adds nothing).
    """
    import pandas as pd

    from dronerange.experiments.sweep import Executor, ResultStore, run_sweep

    jobs = study_jobs(profile, settings)
    result = run_sweep([j for js in jobs.values() for j in js], out,
                       executor=Executor(workers=workers), progress=progress,
                       description="sensitivity")
    wall = sum(float(e.get("wall_s", 0.0)) for e in ResultStore(out).history()
               if e.get("description") == "sensitivity" and e.get("ran"))
    frames = []
    for sid, js in jobs.items():
        keys = {j.key for j in js}
        frames.append(final_rows(result.points[result.points["job"].isin(keys)], sid))
    return pd.concat(frames, ignore_index=True), wall


def write_sensitivity(folder: Path, target: Path, profile: StudyProfile,
                      settings: Sequence[Setting], *, workers: int | None = None,
                      progress: bool = True, command: str = "",
                      notes: Sequence[str] = ()) -> Path:
    """Run the study into ``folder`` (resumable) and write its section to ``target``.

    Writes ``sensitivity_final.csv`` in the folder and ``sensitivity.png`` beside the
    section; returns the figure's path. ``notes`` are sentences for the header.
    """
    final, wall = run_study(profile, settings, folder, workers=workers, progress=progress)
    final.to_csv(folder / "sensitivity_final.csv", index=False)
    figure = draw_figure(final, settings, target.parent / "sensitivity.png")
    target.write_text(section_md(final, settings, profile=profile, wall_s=wall,
                                 figure=figure.name, command=command, notes=notes))
    return figure


__all__ = ["ALPHAS", "BELIEF_VARIANTS", "NOT_BUILT", "SETTINGS", "STUDY_PROFILES", "Setting",
           "StudyJob", "StudyProfile", "claims_md", "draw_figure",
           "ensure_variants", "final_rows", "paired_difference", "run_study", "section_md",
           "select_settings", "study_jobs", "study_profile", "write_sensitivity"]
