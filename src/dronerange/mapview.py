"""Pictures of a map: its graph, its base and what is reachable (`dronerange map` draws them).

Draws the flight graph, the base, and the truly reachable set at one
configuration; given a belief saved by ``simulate --save-belief FILE``, also
the learned reachable set ``D^t`` and the frontier set (DESIGN §6). Every
picture has a legend with counts, a scale bar, a north arrow and a wind arrow.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from dronerange import constants as k
from dronerange.configuration import Configuration

# Colours (colour-blind friendly: Okabe-Ito) and the order they appear in the legend.
COLOURS = {
    "edge": "#c4c4c4",
    "reachable_edge": "#8fd1bd",
    "reachable": "#009E73",  # truly reachable (and learned, when a belief is given)
    "missed": "#E69F00",  # truly reachable, not (yet) in the learned set
    "overreach": "#D55E00",  # in the learned set, not truly reachable
    "unreachable": "#8c8c8c",
    "frontier": "#000000",
    "base": "#0072B2",
}


@dataclass(frozen=True)
class MapPicture:
    """What a picture shows, as counts (also printed by the command)."""

    spec: str
    n_nodes: int
    n_edges: int
    base: int
    budget_j: float
    truly_reachable: int
    learned_reachable: int | None = None
    frontier: int | None = None
    recall: float | None = None
    precision: float | None = None

    def as_dict(self) -> dict[str, Any]:
        """The counts as JSON keys (the spec under ``"map"``, as everywhere else)."""
        return {("map" if key == "spec" else key): value
                for key, value in self.__dict__.items() if value is not None}


def _nice_length(span_m: float) -> float:
    """A round scale-bar length near a fifth of ``span_m``."""
    target = max(span_m / 5.0, 1.0)
    exponent = 10 ** math.floor(math.log10(target))
    for step in (1.0, 2.0, 2.5, 5.0, 10.0):
        if step * exponent >= target:
            return step * exponent
    return 10.0 * exponent  # pragma: no cover


def _length_label(metres: float) -> str:
    return f"{metres / 1000:g} km" if metres >= 1000 else f"{metres:g} m"


def plot_map(world: Any, config: Configuration, path: str | Path, *,
             belief: Any | None = None, phi: float = k.PHI, title: str | None = None
             ) -> MapPicture:
    """Draw ``world`` at ``config`` into ``path`` (PNG); returns what it shows.

    ``title`` names the map (the spec as the user wrote it; the normalised spec
    by default).
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.collections import LineCollection
    from mpl_toolkits.axes_grid1.anchored_artists import AnchoredSizeBar

    from dronerange.geo import edge_lines, street_edges

    g = world.graph
    truth, learned, frontier = node_sets(world, config, belief=belief, phi=phi)

    fig, ax = plt.subplots(figsize=(9.0, 9.6), constrained_layout=True)
    inside = truth.copy()
    inside[g.base] = True
    streets = street_edges(g)  # one a road segment, drawn as the street runs
    lines = edge_lines(g)
    covered = inside[g.tail[streets]] & inside[g.head[streets]]
    for mask, colour, width in ((~covered, COLOURS["edge"], 0.9),
                                (covered, COLOURS["reachable_edge"], 1.3)):
        ax.add_collection(LineCollection([lines[e] for e in streets[mask]], colors=colour,
                                         linewidths=width, zorder=1))
    size = float(np.clip(6000.0 / max(g.n_nodes, 1), 9.0, 60.0))
    dest = np.ones(g.n_nodes, dtype=bool)
    dest[g.base] = False
    groups: list[tuple[str, np.ndarray, str, str]] = []
    if learned is None:
        groups.append(("truly reachable", truth & dest, COLOURS["reachable"], "o"))
        groups.append(("not reachable", ~truth & dest, COLOURS["unreachable"], "o"))
    else:
        groups.append(("reachable, learned", truth & learned, COLOURS["reachable"], "o"))
        groups.append(("reachable, not yet learned", truth & ~learned, COLOURS["missed"], "o"))
        groups.append(("learned, truly out of range", ~truth & learned, COLOURS["overreach"],
                       "X"))
        groups.append(("not reachable", ~truth & ~learned & dest, COLOURS["unreachable"], "o"))
    for label, mask, colour, marker in groups:
        ax.scatter(g.x[mask], g.y[mask], s=size * (1.6 if marker == "X" else 1.0), c=colour,
                   marker=marker, linewidths=0, zorder=3,
                   label=f"{label} ({int(mask.sum())})")
    if frontier is not None:
        ax.scatter(g.x[frontier], g.y[frontier], s=size * 3.2, facecolors="none",
                   edgecolors=COLOURS["frontier"], linewidths=1.0, zorder=4,
                   label=f"frontier set ({int(frontier.sum())})")
    ax.scatter([g.x[g.base]], [g.y[g.base]], s=320, marker="*", c=COLOURS["base"],
               edgecolors="white", linewidths=1.2, zorder=5, label=f"base (node {g.base})")

    (x0, x1), (y0, y1), outside = frame(g)
    width, height = x1 - x0, y1 - y0
    pad = 0.06 * max(width, height, 1.0)
    ax.set_xlim(x0 - pad, x1 + pad)
    ax.set_ylim(y0 - pad, y1 + pad)
    ax.set_aspect("equal")
    ax.set_xticks([])
    ax.set_yticks([])

    bar = _nice_length(width)
    ax.add_artist(AnchoredSizeBar(ax.transData, bar, _length_label(bar), loc="lower left",
                                  pad=0.6, borderpad=0.8, sep=5, frameon=True,
                                  size_vertical=max(height, width) / 250))
    ax.annotate("N", xy=(0.95, 0.97), xytext=(0.95, 0.87), xycoords="axes fraction",
                textcoords="axes fraction", ha="center", va="center", fontsize=15,
                fontweight="bold",
                arrowprops={"facecolor": "black", "width": 4, "headwidth": 13,
                            "headlength": 10})
    if config.wind_speed > 0:
        toward = math.radians(config.wind_direction_deg + 180.0)
        dx, dy = 0.05 * math.sin(toward), 0.05 * math.cos(toward)
        cx, cy = 0.87, 0.92
        ax.annotate("", xy=(cx + dx, cy + dy), xytext=(cx - dx, cy - dy),
                    xycoords="axes fraction", textcoords="axes fraction",
                    arrowprops={"arrowstyle": "-|>", "color": COLOURS["base"], "lw": 2.2})
        ax.text(cx, cy - 0.075, f"wind {config.wind_speed:g} m/s", transform=ax.transAxes,
                ha="center", va="top", fontsize=9, color=COLOURS["base"],
                bbox={"facecolor": "white", "edgecolor": "none", "alpha": 0.8, "pad": 1.5})

    legend = ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.01), ncol=3,
                       frameon=False, fontsize=10)
    for handle in legend.legend_handles:
        if handle is not None and hasattr(handle, "set_sizes"):
            handle.set_sizes([150.0 if str(handle.get_label()).startswith("base") else 50.0])
    config_text = (f"payload {config.payload_kg:g} kg, wind {config.wind_speed:g} m/s from "
                   f"{config.wind_direction_deg:g}°")
    subtitle = f"{g.n_nodes} nodes, {g.n_edges} edges, budget {world.budget_j:,.0f} J"
    if learned is not None:
        subtitle += f", learned set at phi = {phi:g}"
    if outside:
        subtitle += f", {outside} outlying nodes beyond the frame"
    place = place_name(world)
    heading = f"{title or world.spec}" + (f" ({place})" if place else "")
    ax.set_title(f"{heading}\n{subtitle}\n{config_text}", fontsize=11)
    if g.crs:  # drawn from OpenStreetMap data: the ODbL asks for the credit on the picture
        ax.text(0.995, 0.005, OSM_CREDIT, transform=ax.transAxes, ha="right", va="bottom",
                fontsize=8, color="#333333",
                bbox={"facecolor": "white", "edgecolor": "none", "alpha": 0.8, "pad": 1.5})
    fig.savefig(path, dpi=120)
    plt.close(fig)

    return _picture(world, truth, learned, frontier)


OSM_CREDIT = "© OpenStreetMap contributors"
# Nodes beyond these quantiles (and more than FRAME_GAP spans from the rest) are left out of the
# frame, so that one long outlying edge does not shrink the map; the subtitle counts them.
FRAME_QUANTILES = (0.005, 0.995)
FRAME_GAP = 0.25


def frame(graph: Any) -> tuple[tuple[float, float], tuple[float, float], int]:
    """The x and y ranges a map picture shows, and how many nodes fall outside them.

    The frame is the nodes' full extent unless a few outlying nodes lie far beyond the bulk
    (more than ``FRAME_GAP`` of the bulk's span past its 0.5%/99.5% quantiles); the base is
    always inside.
    """
    x, y = np.asarray(graph.x, dtype=float), np.asarray(graph.y, dtype=float)
    ranges = []
    for v in (x, y):
        lo, hi = (float(q) for q in np.quantile(v, FRAME_QUANTILES))
        span = max(hi - lo, 1.0)
        lo = float(v.min()) if v.min() >= lo - FRAME_GAP * span else lo - 0.02 * span
        hi = float(v.max()) if v.max() <= hi + FRAME_GAP * span else hi + 0.02 * span
        b = float(v[graph.base])
        ranges.append((min(lo, b), max(hi, b)))
    (x0, x1), (y0, y1) = ranges
    outside = int(np.count_nonzero((x < x0) | (x > x1) | (y < y0) | (y > y1)))
    return (x0, x1), (y0, y1), outside


def place_name(world: Any) -> str:
    """The place a city preset shows (``"Sydney"``; a stand-in says so), else ``""``."""
    spec = str(getattr(world, "spec", ""))
    if not spec.startswith("city:"):
        return ""
    from dronerange.osm import CITIES

    params = dict(item.split("=", 1) for item in spec[5:].split(",") if "=" in item)
    city = CITIES.get(params.get("name", spec[5:].split(",")[0]))
    if city is None:
        return ""
    return city.stand_in or city.title


def node_sets(world: Any, config: Configuration, *, belief: Any | None = None,
              phi: float = k.PHI) -> tuple[np.ndarray, np.ndarray | None, np.ndarray | None]:
    """Masks of the truly reachable set and, given a belief, the learned and frontier sets."""
    from dronerange.evaluation import frontier_set, learned_reachable
    from dronerange.planning import truly_reachable

    truth, _, _ = truly_reachable(world.kernel, world.true_energy(config),
                                  world.true_energy(config.empty()), world.budget_for(config))
    if belief is None:
        return truth, None, None
    learned = learned_reachable(world, belief, config, phi)
    return truth, learned, frontier_set(world, learned)


def _picture(world: Any, truth: np.ndarray, learned: np.ndarray | None,
             frontier: np.ndarray | None) -> MapPicture:
    g = world.graph
    picture = MapPicture(spec=world.spec, n_nodes=g.n_nodes, n_edges=g.n_edges, base=g.base,
                         budget_j=float(world.budget_j), truly_reachable=int(truth.sum()))
    if learned is None or frontier is None:
        return picture
    hit = int((learned & truth).sum())
    n_true, n_learned = int(truth.sum()), int(learned.sum())
    return MapPicture(**{**picture.__dict__, "learned_reachable": n_learned,
                         "frontier": int(frontier.sum()),
                         "recall": hit / n_true if n_true else 1.0,
                         "precision": hit / n_learned if n_learned else 1.0})


def picture_counts(world: Any, config: Configuration, *, belief: Any | None = None,
              phi: float = k.PHI) -> MapPicture:
    """The counts a picture would show, without drawing it."""
    return _picture(world, *node_sets(world, config, belief=belief, phi=phi))
