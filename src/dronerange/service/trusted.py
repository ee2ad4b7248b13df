"""What a log's belief trusted: the deliveries whose reports it learned, replayed read-only.

A report counts when the quarantine rule (:mod:`dronerange.service.quarantine`) learned it at
once or an operator released it later; one still held, or discarded, does not. Whatever
reads a log for another purpose (``dronerange calibrate --db``) uses this, so a faulty
drone that cannot poison the belief cannot poison a calibration either.
"""

from __future__ import annotations

from pathlib import Path

from dronerange.belief import make_belief
from dronerange.errors import DroneRangeError, StorageError
from dronerange.maps import load_world
from dronerange.physics.noise import prior_scale
from dronerange.service.quarantine import QuarantineBoard, replay
from dronerange.service.state import prior_rng
from dronerange.service.store.sqlite import read_log_file


def learned_deliveries(path: Path) -> tuple[set[int], int]:
    """The deliveries of a SQLite log whose reports its belief learned, and how many not.

    The log is replayed without its lock (beside a running service) into the prior its
    ``meta`` names, with the operator's releases and discards where they were taken.
    """
    meta, reports, actions = read_log_file(path)
    missing = [key for key in ("map", "belief", "seed") if key not in meta]
    if missing:
        raise StorageError(f"{path}: the log's meta has no {', '.join(missing)}")
    try:
        world = load_world(meta["map"])
    except DroneRangeError as exc:
        raise StorageError(f"{path}: the map the log names ({meta['map']}) cannot be "
                           f"loaded: {exc}") from None
    belief = make_belief(meta["belief"], world.graph, prior_rng(int(meta["seed"])),
                         **prior_scale(world))
    learned: set[int] = set()
    for report, verdict in replay(belief, QuarantineBoard(), reports, actions,
                                  released=lambda r: learned.add(r.delivery_id)):
        if not verdict.held:
            learned.add(report.delivery_id)
    return learned, len(reports) - len(learned)
