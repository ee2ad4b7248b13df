r"""Instruction counts per request by shared object, under callgrind (load-independent).

Runs N Frontier requests (evaluation after every request) on ``random:n=200`` with the
chosen engine inside the process valgrind starts; run it twice with two request counts
and difference the totals per object (``--diff``) to take the imports and set-up out:

    valgrind --tool=callgrind --callgrind-out-file=/tmp/cg/a.out \
        .venv/bin/python benchmarks/callgrind_requests.py --requests 20
    valgrind --tool=callgrind --callgrind-out-file=/tmp/cg/b.out \
        .venv/bin/python benchmarks/callgrind_requests.py --requests 220
    .venv/bin/python benchmarks/callgrind_requests.py --diff /tmp/cg/a.out /tmp/cg/b.out 200

The per-object totals come from ``callgrind_annotate`` (valgrind's own tool).
"""

from __future__ import annotations

import argparse
import re
import subprocess
from collections import defaultdict

# Where a function's instructions are booked, by a word of its file or object path.
PARTS = (("native engine (Rust)", ("dronerange_native", "/native/src/", ".cargo/registry",
                                   "/rustc/")),
         ("scipy", ("scipy",)), ("numpy", ("numpy",)),
         ("Python interpreter", ("Python-3", "libpython")),
         ("libc, libm", ("libc.so", "libm.so", "glibc", "./malloc/", "./string/", "sysdeps")))


def per_part(path: str) -> dict[str, int]:
    """Self instructions of one callgrind output file, per part of the process (PARTS)."""
    text = subprocess.run(["callgrind_annotate", "--inclusive=no", "--threshold=100", path],
                          capture_output=True, text=True, check=True).stdout
    totals: dict[str, int] = defaultdict(int)
    for line in text.splitlines():
        match = re.match(r"\s*([\d,]+)\s+\([^)]*\)\s+(\S.*)$", line)
        if not match or "PROGRAM TOTALS" in line:
            continue
        where = match.group(2)
        part = next((name for name, words in PARTS if any(w in where for w in words)),
                    "other")
        totals[part] += int(match.group(1).replace(",", ""))
    return dict(totals)


def diff(first: str, second: str, requests: int) -> None:
    a, b = per_part(first), per_part(second)
    rows = sorted(((b.get(k, 0) - a.get(k, 0)) / requests, k) for k in set(a) | set(b))
    total = sum(r[0] for r in rows)
    print(f"instructions per request: {total:,.0f}")
    print("| part | instructions / request | share |\n|---|---:|---:|")
    for count, name in reversed(rows):
        print(f"| {name} | {count:,.0f} | {count / total:.1%} |")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--requests", type=int, default=50)
    parser.add_argument("--engine", default="native")
    parser.add_argument("--diff", nargs=3, metavar=("FIRST", "SECOND", "REQUESTS"))
    args = parser.parse_args()
    if args.diff:
        diff(args.diff[0], args.diff[1], int(args.diff[2]))
        return
    from dronerange.maps import load_world
    from dronerange.sim import SimulationSettings, simulate

    world = load_world("random:n=200", engine=args.engine)
    simulate(world, SimulationSettings(strategy="frontier", requests=args.requests, seed=1))


if __name__ == "__main__":
    main()
