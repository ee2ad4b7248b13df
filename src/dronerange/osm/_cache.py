"""The on-disk cache of cleaned graphs, keyed by file content, options and library versions."""

from __future__ import annotations

import hashlib
import json
import os
import re
from dataclasses import asdict
from pathlib import Path

import numpy as np

from dronerange.graph import CleaningReport, Graph
from dronerange.osm._options import LoadOptions

CACHE_DIR_ENV = "DRONERANGE_CACHE_DIR"
# 2: stores the crs; 3: lat/lon beat a wrong CRS; 4: each street's shape
CACHE_FORMAT = "dronerange-osm-graph-4"


def cache_dir() -> Path:
    """The user cache folder for cleaned graphs (never next to the input data)."""
    env = os.environ.get(CACHE_DIR_ENV)
    if env:
        return Path(env).expanduser()
    xdg = os.environ.get("XDG_CACHE_HOME")
    base = Path(xdg).expanduser() if xdg else Path.home() / ".cache"
    return base / "dronerange"




def _file_hash(path: Path) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def _library_versions() -> dict[str, str]:
    from importlib.metadata import PackageNotFoundError, version

    found = {}
    for package in ("osmnx", "osmium"):
        try:
            found[package] = version(package)
        except PackageNotFoundError:
            found[package] = "absent"
    return found


def _cache_path(path: Path, options: LoadOptions) -> Path:
    """Cache file of ``path`` under ``options`` (content hash, options, library versions)."""
    key = json.dumps({"format": CACHE_FORMAT, "sha256": _file_hash(path),
                      "options": asdict(options), "libraries": _library_versions()},
                     sort_keys=True)
    digest = hashlib.sha256(key.encode()).hexdigest()[:24]
    stem = re.sub(r"[^A-Za-z0-9_.-]", "_", path.name)
    return cache_dir() / "osm" / f"{stem}-{digest}.npz"


def _save_cached(file: Path, graph: Graph, notes: list[str]) -> None:
    file.parent.mkdir(parents=True, exist_ok=True)
    report = graph.report
    tmp = file.with_name(f".{file.name}.{os.getpid()}.tmp")
    with open(tmp, "wb") as fh:
        np.savez_compressed(
            fh, format=np.array(CACHE_FORMAT), x=graph.x, y=graph.y, tail=graph.tail,
            head=graph.head, length_m=graph.length_m, base=np.array(graph.base),
            osm_id=graph.osm_id if graph.osm_id is not None else np.zeros(0, np.int64),
            has_osm_id=np.array(graph.osm_id is not None),
            crs=np.array(graph.crs or ""),
            has_shapes=np.array(graph.shape_ptr is not None),
            shape_ptr=graph.shape_ptr if graph.shape_ptr is not None else np.zeros(0, np.int64),
            shape_xy=graph.shape_xy if graph.shape_xy is not None else np.zeros((0, 2)),
            report=np.array([report.self_loops, report.parallel_edges,
                             report.dropped_nodes, report.dropped_edges]),
            notes=np.array(notes, dtype=str),
        )
    os.replace(tmp, file)


def _load_cached(file: Path) -> tuple[Graph, list[str]] | None:
    try:
        with np.load(file, allow_pickle=False) as data:
            if str(data["format"]) != CACHE_FORMAT:
                return None
            loops, parallel, nodes, edges = (int(v) for v in data["report"])
            shaped = bool(data["has_shapes"])
            graph = Graph(
                x=data["x"], y=data["y"], tail=data["tail"], head=data["head"],
                length_m=data["length_m"], base=int(data["base"]),
                osm_id=data["osm_id"] if bool(data["has_osm_id"]) else None,
                report=CleaningReport(loops, parallel, nodes, edges),
                crs=str(data["crs"]) or None,
                shape_ptr=data["shape_ptr"] if shaped else None,
                shape_xy=data["shape_xy"] if shaped else None,
            )
            return graph, [str(n) for n in data["notes"]]
    except (OSError, ValueError, KeyError):
        return None

