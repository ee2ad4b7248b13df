"""The report's city table: each extract's size against the paper's square, and stand-ins.

The paper crops its cities to 2 km (Berlin, Los Angeles, London, New York, Seoul) and 5 km
(Astana, Sydney, Dubai) squares; the offline extracts are often smaller, and two cities
are stand-ins. The table says so per city, so nobody reads a small extract as the paper's.
"""

from __future__ import annotations

from collections.abc import Sequence

from dronerange.maps import load_world, parse_spec

FILLS = 0.95  # an extent this share of the square's side counts as the square itself


def city_extracts_md(specs: Sequence[str]) -> str:
    """A Markdown table of the ``city:`` maps among ``specs`` (empty when there are none)."""
    from dronerange.osm import CITIES

    rows = []
    for spec in specs:
        kind, params = parse_spec(spec)
        if kind != "city":
            continue
        name = str(params["name"])
        city = CITIES[name]
        g = load_world(spec).graph
        width, height = (g.x.max() - g.x.min()) / 1000, (g.y.max() - g.y.min()) / 1000
        side = city.crop_m / 1000
        fills = min(width, height) >= FILLS * side  # cropped to the square (or as big)
        size = (f"fills the paper's {side:g} km square" if fills else
                f"smaller than the paper's {side:g} km square "
                f"({width * height / side**2:.0%} of its area)")
        rows.append(f"| {city.title} | `{city.file}` | {width:.1f} x {height:.1f} | {side:g} "
                    f"| {g.n_nodes:,} | {g.n_edges:,} | {size}"
                    + (f"; stand-in: {city.stand_in}" if city.stand_in else "") + " |")
    if not rows:
        return ""
    return "\n".join([
        "City extracts against the paper's squares (the extent of the graph's nodes):", "",
        "| city | file | extent km | paper km | nodes | edges | note |",
        "|---|---|---|---:|---:|---:|---|", *rows, ""])
