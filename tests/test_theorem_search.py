"""``reproduce theorem``: the stall test, the verdict and the search on small maps."""

from __future__ import annotations

import numpy as np
import pytest

from _helpers import ref_truly_reachable
from dronerange.configuration import Configuration
from dronerange.experiments import theorem as th
from dronerange.maps import load_world

A, B, C = (np.array(m, dtype=bool) for m in ([1, 0, 0], [1, 1, 0], [1, 1, 1]))


def test_stalled_from_by_hand() -> None:
    marks = [0, 10, 20, 30, 40]
    assert th.stalled_from([A, A, B, B, B], marks, 0.5) == 20  # the same set from request 20
    assert th.stalled_from([A, A, B, C, C], marks, 0.5) is None  # 10 of 40 requests < 50%
    assert th.stalled_from([A, A, A, A, A], marks, 0.5) == 0
    assert th.stalled_from([A, B, A, A], [0, 25, 50, 75], 0.25) == 50  # seen before: anew
    assert th.checkpoints(40, 10) == marks and th.checkpoints(45, 20) == [0, 20, 40, 45]


def test_equality_needs_both_inclusions() -> None:
    d = B  # D = {0, 1}
    superset = th.summarise_run([A, C, C], [0, 10, 20], d, 0.5)  # D^t contains D: 3 for 2
    assert not superset.equal and superset.missing == () and superset.extra == (2,)
    subset = th.summarise_run([A, A, A], [0, 10, 20], d, 0.5)
    assert not subset.equal and subset.missing == (1,) and subset.never_changed
    left = th.summarise_run([A, B, C, B, B], [0, 10, 20, 30, 40], d, 0.5)
    assert left.equal_from == 30 and left.first_equal == 10 and not left.never_changed
    gone = th.summarise_run([A, B, C], [0, 10, 20], d, 0.5)
    assert not gone.equal and gone.first_equal == 10 and gone.extra == (2,)


def _learned(missing: tuple[int, ...] = (), equal: bool = True, stalled: int | None = None,
             never_changed: bool = False) -> th.Learned:
    return th.Learned(learned=5 - len(missing), missing=missing, extra=(),
                      equal_from=0 if equal else None, first_equal=0 if equal else None,
                      never_changed=never_changed, stalled_from=stalled)


def _outcome(sp: th.Learned, fr: th.Learned, ratio: float = 1.0) -> th.Outcome:
    return th.Outcome(map_spec="grid:n=4", belief="paper", config=Configuration(0, 0, 0),
                      seed=1, truly_reachable=5, sp=sp, fr=fr, long_edge_ratio=ratio)


def test_the_remark_needs_a_stall_short_of_d_and_frontier_equal_to_d() -> None:
    stalled = _learned((3, 4), equal=False, stalled=300)
    assert _outcome(stalled, _learned()).found
    assert not _outcome(_learned(stalled=300), _learned()).found  # ShortestPath has D
    assert not _outcome(_learned((3,), equal=False), _learned()).found  # still growing
    assert not _outcome(stalled, _learned((4,), equal=False)).found  # Frontier misses some


def test_degenerate_cases_are_flagged() -> None:
    assert _outcome(_learned(), _learned()).degenerate == []
    flat = _outcome(_learned((2,), equal=False, never_changed=True), _learned())
    assert flat.degenerate == ["ShortestPath's D^t never changes from request 0"]
    far = _outcome(_learned((2,), equal=False), _learned(), ratio=27.0)
    assert far.degenerate == ["a missed destination's optimal trip has an edge 27x the map's "
                              "median"]


def test_long_edge_ratio_is_the_longest_edge_of_the_optimal_trip() -> None:
    """Against a hand-written Dijkstra on the true energies (both legs)."""
    import heapq

    world = load_world("random:n=30,k=4,seed=3")
    g = world.graph
    config = Configuration(0.5, 6.0, 120.0)
    loaded, empty = world.true_energies(config)

    def path_edges(weights: np.ndarray, outbound: bool, target: int) -> list[int]:
        dist, via = {g.base: 0.0}, {g.base: -1}
        heap = [(0.0, g.base)]
        while heap:
            d, u = heapq.heappop(heap)
            if d > dist[u]:
                continue
            for e in range(g.n_edges):
                a, b = (g.tail[e], g.head[e]) if outbound else (g.head[e], g.tail[e])
                if a == u and d + weights[e] < dist.get(b, np.inf):
                    dist[b], via[b] = d + weights[e], e
                    heapq.heappush(heap, (dist[b], b))
        edges, v = [], target
        while via[v] >= 0:
            e = via[v]
            edges.append(e)
            v = g.tail[e] if outbound else g.head[e]
        return edges

    missed = [3, 7, 11]
    median = float(np.median(g.length_m))
    slow = max(max(g.length_m[path_edges(loaded, True, v) + path_edges(empty, False, v)])
               for v in missed) / median
    assert th.long_edge_ratio(world, config, missed) == pytest.approx(slow)
    assert th.long_edge_ratio(world, config, []) == 0.0


def test_search_counts_d_like_the_reference_and_skips_missing_maps(tmp_path) -> None:  # type: ignore[no-untyped-def]
    search = th.Search(maps=("grid:n=5,seed=2", "random:n=30,k=4,seed=1",
                             "osm:path=/nonexistent/none.osm"),
                       beliefs=("paper-c1-0",), configurations=1, seeds=(1,), requests=40,
                       every=10)
    outcomes, skipped, _ = th.run_search(search, tmp_path, progress=False)
    assert len(outcomes) == 2 and len(skipped) == 1 and "skipped" in skipped[0]
    assert [o.map_spec for o in outcomes] == ["grid:n=5,seed=2", "random:n=30,k=4,seed=1"]
    for o in outcomes:
        world = load_world(o.map_spec)
        truth = ref_truly_reachable(world, o.config)
        assert o.truly_reachable == len(truth)
        for r in (o.sp, o.fr):
            assert set(r.missing) <= set(truth) and not set(r.extra) & set(truth)
            assert r.learned == len(truth) - len(r.missing) + len(r.extra)
            assert r.equal == (not r.missing and not r.extra)
    text = th.theorem_md(search, outcomes, skipped, wall_s=1.0)
    assert text.startswith(th.THEOREM_TITLE) and "**Theorem 1 as stated**" in text
    assert f"| Frontier | {sum(o.fr.equal for o in outcomes)} of 2" in text
    assert f"shown by {sum(o.found for o in outcomes)} of 2 run pairs" in text
    assert "osm:path=/nonexistent/none.osm` skipped" in text
    for family in ("grid", "random"):  # one row per family and strategy, one run pair each
        mine = [o for o in outcomes if o.map_spec.startswith(family)]
        assert f"| {family} | Frontier | 1 | {sum(o.fr.equal for o in mine)} of 1" in text


def _points(strategy: str, truth: str, learned: list[str], n: int = 4) -> dict[str, list]:  # type: ignore[type-arg]
    marks = [0, 10, 20][:len(learned)]
    return {"map": ["grid:n=2"] * len(marks), "payload_kg": 0.5, "wind_speed": 1.0,
            "wind_direction_deg": 90.0, "belief": "paper", "seed": 1, "strategy": strategy,
            "requests_done": marks, "learned_nodes": learned, "truth_nodes": truth,
            "n_nodes": n, "long_edge_ratio": 0.0}


def test_stored_sets_equal_d_only_with_both_inclusions() -> None:
    """D = {1, 2} on a 4-node map: Frontier's D^t grows to {1, 2, 3} (contains D, larger:
    not equal, extra 3); ShortestPath's reaches {1, 2} at request 10 and stays (equal from
    10)."""
    import pandas as pd

    points = pd.concat([pd.DataFrame(_points("frontier", "1 2", ["", "1 2 3", "1 2 3"])),
                        pd.DataFrame(_points("shortest-path", "1 2", ["1", "1 2", "1 2"]))])
    search = th.Search(maps=("grid:n=2",), configurations=1, seeds=(1,), requests=20, every=10)
    (o,) = th.outcomes_of(points, search)
    assert o.truly_reachable == 2 and o.config == Configuration(0.5, 1.0, 90.0)
    assert not o.fr.equal and o.fr.missing == () and o.fr.extra == (3,) and o.fr.learned == 3
    assert o.sp.equal and o.sp.equal_from == 10 and o.sp.missing == o.sp.extra == ()
    text = th.theorem_md(search, [o], [], wall_s=1.0)
    assert "| Frontier | 0 of 1 | 0 of 1 |" in text
    assert "| ShortestPath | 1 of 1 (requests to equality: median 10, at most 10) |" in text
    assert "missing none; extra 3" in text  # the run that contains D is reported, not counted


def test_the_search_resumes_without_recomputing(tmp_path, monkeypatch) -> None:  # type: ignore[no-untyped-def]
    from dronerange.experiments.sweep import Executor, ResultStore

    search = th.Search(maps=("grid:n=4,seed=1",), beliefs=("paper",), configurations=1,
                       seeds=(1, 2), requests=20, every=10)
    first, _, _ = th.run_search(search, tmp_path, progress=False)
    files = sorted((tmp_path / "jobs").glob("*.parquet"))
    assert len(files) == 4  # 1 map x 1 configuration x 1 belief x 2 seeds x 2 strategies

    def never(self: th.TheoremJob, keep_rows: bool = False) -> None:
        raise AssertionError("recomputed a stored run")

    with monkeypatch.context() as m:
        m.setattr(th.TheoremJob, "run", never)
        again, _, _ = th.run_search(search, tmp_path, progress=False)
    assert again == first and len(ResultStore(tmp_path).history()) == 1
    files[0].unlink()  # one run lost: only it runs again, in worker processes this time
    third, _, _ = th.run_search(search, tmp_path, executor=Executor(workers=2),
                                progress=False)
    assert third == first and ResultStore(tmp_path).history()[-1]["ran"] == 1


def test_jobs_key_the_configuration_and_the_belief() -> None:
    search = th.Search(maps=("grid:n=4,seed=1",), configurations=2, seeds=(1,), requests=20,
                       every=10)
    jobs = th.search_jobs(search)
    assert len(jobs) == 2 * 2 * 2 and len({j.key for j in jobs}) == 8
    assert {j.settings.belief for j in jobs} == {"paper", "paper:c1=0.0"}
    assert {j.config for j in jobs} == set(search.configs())


def test_the_command_runs_any_request_count_on_the_three_families(tmp_path) -> None:  # type: ignore[no-untyped-def]
    """The >= 20,000-request study is this command with --requests 20000 (run small here)."""
    import subprocess
    import sys

    out = tmp_path / "theorem.md"
    proc = subprocess.run(
        [sys.executable, "-m", "dronerange.cli", "reproduce", "theorem", "--maps",
         "grid:n=5,seed=2;random:n=30,k=4,seed=1", "--configurations", "1", "--seeds", "1",
         "--requests", "60", "--every", "20", "--out", str(out), "--folder",
         str(tmp_path / "runs"), "--no-progress"],
        capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert "Frontier's D^t equals D in" in proc.stdout
    text = out.read_text()
    assert "60 requests per run" in text and "every 20 requests" in text
    assert len(list((tmp_path / "runs" / "jobs").glob("*.parquet"))) == 2 * 2 * 2


@pytest.mark.parametrize("bad", ["--requests=0", "--seeds=a", "--out=x.txt", "--every=0",
                                 "--maps=nosuch:1", "--maps=grid:n=4,bogus=1"])
def test_command_refuses_bad_options(bad: str, capsys: pytest.CaptureFixture[str],
                                     monkeypatch: pytest.MonkeyPatch) -> None:
    import sys

    from dronerange.cli import main

    monkeypatch.setattr(sys, "argv", ["dronerange", "reproduce", "theorem", bad,
                                      "--no-progress"])
    with pytest.raises(SystemExit) as exc:
        main()
    err = capsys.readouterr().err
    assert exc.value.code == 2 and err.startswith("error: ") and len(err.splitlines()) == 1


def test_the_estimate_counts_only_the_runs_not_stored(tmp_path) -> None:  # type: ignore[no-untyped-def]
    search = th.Search(maps=("grid:n=4,seed=1",), beliefs=("paper",), configurations=1,
                       seeds=(1,), requests=20, every=10)
    assert th.estimate_search(search, tmp_path).startswith("2 runs to do (40 requests)")
    th.run_search(search, tmp_path, progress=False)
    assert th.estimate_search(search, tmp_path).startswith("0 runs to do (0 requests)")
