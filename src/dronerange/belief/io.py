"""Belief files: one ``.npz`` archive, no pickles (format in docs/core.md, "The belief file").

A belief file is checked before any of it is used: its size on disk and its members'
decompressed sizes against what a belief of the map can hold (a zip bomb is refused
before it is inflated), every array numeric (an object array would be a pickle), the
shapes of the map, finite values, non-negative counts and sums. Each defect is a one-line
:class:`~dronerange.errors.BeliefFileError` naming the file.
"""

from __future__ import annotations

import os
import zipfile
import zlib
from pathlib import Path

import numpy as np

from dronerange import constants as k
from dronerange.belief.base import Belief
from dronerange.belief.registry import belief_class
from dronerange.errors import BeliefFileError
from dronerange.graph import Graph
from dronerange.inputfiles import is_pickle

BELIEF_FORMAT = "dronerange-belief/1"
SLACK_BYTES = 64 << 20  # beyond the map's own arrays: a learned model's extra state
REQUIRED = ("meta_belief", "meta_map_fingerprint", "meta_map_spec", "prior_ratio",
            "known_sum", "known_count", "flown", "nearest_flown_m", "xtx", "xty", "yty",
            "n_measurements", "params")
NON_NEGATIVE = ("prior_ratio", "known_sum", "known_count", "nearest_flown_m", "yty",
                "n_measurements", "params")
MAY_BE_INFINITE = ("nearest_flown_m",)  # inf: no flown edge near yet


def max_belief_bytes(graph: Graph) -> int:
    """The most bytes a belief of ``graph`` may take decompressed."""
    return 4 * (3 * k.N_BUCKETS + 4) * graph.n_edges * 8 + SLACK_BYTES


def _shapes(graph: Graph) -> dict[str, tuple[int, ...]]:
    from dronerange.belief.buckets import N_FEATURES

    e, b = graph.n_edges, k.N_BUCKETS
    return {"prior_ratio": (b, e), "known_sum": (b, e), "known_count": (b, e),
            "flown": (e,), "nearest_flown_m": (e,), "xtx": (N_FEATURES, N_FEATURES),
            "xty": (N_FEATURES,), "yty": (), "n_measurements": (), "params": (4,)}


def _read_arrays(path: str | Path, graph: Graph) -> dict[str, np.ndarray]:
    """Every array of the archive, after its sizes are checked."""
    limit = max_belief_bytes(graph)
    try:
        size = os.stat(path).st_size
        with open(path, "rb") as fh:
            head = fh.read(8)
    except OSError as exc:
        raise BeliefFileError(f"{path}: not a readable belief file ({exc})") from None
    if is_pickle(head):
        raise BeliefFileError(f"{path}: a Python pickle, not a belief file; pickles are never "
                              "loaded (they can run code); write one with --save-belief")
    if size > limit:
        raise BeliefFileError(f"{path}: {size} bytes, more than a belief of this map can "
                              f"hold ({limit}); not a belief file")
    try:
        with zipfile.ZipFile(path) as archive:
            inflated = sum(info.file_size for info in archive.infolist())
    except (zipfile.BadZipFile, OSError):
        raise BeliefFileError(f"{path}: not a readable belief file (not a complete .npz "
                              "archive; write one with --save-belief)") from None
    if inflated > limit:
        raise BeliefFileError(f"{path}: its arrays take {inflated} bytes decompressed, more "
                              f"than a belief of this map can hold ({limit}); refused before "
                              "decompressing")
    try:
        with np.load(path, allow_pickle=False) as data:
            return {key: data[key] for key in data.files}
    except ValueError as exc:
        if "pickle" in str(exc) or "Object arrays" in str(exc):
            raise BeliefFileError(f"{path}: holds an object array (a pickle); pickles are "
                                  "never loaded (they can run code)") from None
        raise BeliefFileError(f"{path}: not a readable belief file ({exc})") from None
    except (EOFError, TypeError, zipfile.BadZipFile, zlib.error, OSError):  # cut members
        raise BeliefFileError(f"{path}: not a readable belief file (not a complete .npz "
                              "archive; write one with --save-belief)") from None


def _check_arrays(path: str | Path, state: dict[str, np.ndarray], graph: Graph) -> None:
    """Kinds, shapes and values, each defect one line."""
    for key, arr in state.items():
        if key.startswith("meta_"):
            if arr.shape != () or arr.dtype.kind != "U":
                raise BeliefFileError(f"{path}: {key} must be one text value")
        elif arr.dtype.kind not in "biuf":
            raise BeliefFileError(f"{path}: {key} holds {arr.dtype} values, not numbers")
    for key, shape in _shapes(graph).items():
        if state[key].shape != shape:
            raise BeliefFileError(f"{path}: {key} has shape {state[key].shape}, expected "
                                  f"{shape} (the map has {graph.n_edges} edges)")
    if state["flown"].dtype.kind != "b" or state["known_count"].dtype.kind not in "iu":
        raise BeliefFileError(f"{path}: flown must be booleans and known_count integers")
    for key, arr in state.items():
        if key.startswith("meta_") or arr.dtype.kind == "b":
            continue
        bad = np.isnan(arr) if key in MAY_BE_INFINITE else ~np.isfinite(arr)
        if np.any(bad):
            raise BeliefFileError(f"{path}: {key} holds NaN or infinite values")
        if key in NON_NEGATIVE and np.any(arr < 0):
            raise BeliefFileError(f"{path}: {key} holds negative values")


def save_belief(belief: Belief, path: str | Path, *, map_fingerprint: str, spec: str) -> None:
    """Write a belief as ``.npz`` (format documented in docs/core.md, "The belief file").

    Parameters
    ----------
    belief
        The belief to save (its state arrays, no pickled objects).
    path
        The file to write.
    map_fingerprint
        The map's fingerprint (``World.fingerprint``): :func:`load_belief` checks it.
    spec
        The map's normalised spec, stored for people reading the file.
    """
    meta = {"format": BELIEF_FORMAT, "belief": belief.name,
            "map_fingerprint": map_fingerprint, "map_spec": spec}
    arrays = {f"meta_{key}": np.array(value) for key, value in meta.items()}
    with open(path, "wb") as fh:
        np.savez_compressed(fh, **arrays, **belief.state())  # type: ignore[arg-type]


def load_belief(path: str | Path, graph: Graph, *, map_fingerprint: str | None = None
                ) -> Belief:
    """Read a belief written by :func:`save_belief`, checking it fits ``graph``.

    Parameters
    ----------
    path
        A file written by :func:`save_belief`.
    graph
        The map's graph: its edge count must match the file's.
    map_fingerprint
        When given, the file's map fingerprint must equal it.

    Returns
    -------
    Belief
        The belief, exactly as saved.

    Raises
    ------
    BeliefFileError
        One line naming the problem: unreadable, another format, incomplete, another map.
    """
    state = _read_arrays(path, graph)
    if str(state.get("meta_format", "")) != BELIEF_FORMAT:
        raise BeliefFileError(f"{path}: not a {BELIEF_FORMAT} file")
    missing = [key for key in REQUIRED if key not in state]
    if missing:
        raise BeliefFileError(f"{path}: incomplete belief file, missing {', '.join(missing)}")
    if map_fingerprint is not None and str(state["meta_map_fingerprint"]) != map_fingerprint:
        raise BeliefFileError(
            f"{path}: belief was learned on map {state['meta_map_spec']} "
            f"(fingerprint {state['meta_map_fingerprint']}), not this map"
        )
    _check_arrays(path, state, graph)
    c1, c2, ridge, min_n = state["params"]
    cls = belief_class(str(state["meta_belief"]))
    belief = cls(graph, np.random.default_rng(0), c1=float(c1), c2=float(c2),
                 ridge=float(ridge), min_measurements=int(min_n),
                 prior_ratio=state["prior_ratio"])
    try:
        belief.restore(state)
    except KeyError as exc:
        raise BeliefFileError(f"{path}: incomplete {belief.name} belief file, missing {exc}"
                              ) from None
    except (ValueError, TypeError, IndexError) as exc:  # a learned model's own arrays
        raise BeliefFileError(f"{path}: not a usable {belief.name} belief ({exc})") from None
    return belief
