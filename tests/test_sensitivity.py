"""The sensitivity study: its settings (map key, belief option), pairing and claims."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from _helpers import make_graph
from dronerange.belief import make_belief
from dronerange.belief.paper import PaperBelief
from dronerange.configuration import Configuration
from dronerange.errors import ParameterError
from dronerange.experiments import sensitivity as sens
from dronerange.maps import fingerprint, load_world, normalise_spec
from dronerange.physics.paper import DEFAULT as PAPER
from dronerange.physics.structures import StructureCost, with_structures

SQUARE = make_graph([(0, 0), (100, 0), (100, 100), (0, 100)], [(0, 1), (1, 2), (2, 3), (3, 0)])
CONFIG = Configuration(0.5, 4.0, 30.0)


def test_structures_add_e_c_on_sheltered_edges_only() -> None:
    shelter = np.array([0.0, 0.4, 0.0, 0.9, 0.0, 0.0, 0.2, 0.0])
    plain = PAPER.edge_energies(SQUARE, shelter, CONFIG)
    loaded, empty = StructureCost(PAPER, 150.0).edge_energies(SQUARE, shelter, CONFIG)
    expected = np.where(shelter > 0, 150.0, 0.0)
    np.testing.assert_allclose(loaded - plain[0], expected, atol=1e-9)
    np.testing.assert_allclose(empty - plain[1], expected, atol=1e-9)
    assert with_structures(PAPER, 0.0) is PAPER


def test_structure_key_defaults_off_and_changes_the_world() -> None:
    assert normalise_spec("grid:n=5,seed=1,structure_j=0") == normalise_spec("grid:n=5,seed=1")
    assert fingerprint("grid:n=5,seed=1,structure_j=0") == fingerprint("grid:n=5,seed=1")
    plain, heavy = load_world("grid:n=5,seed=1"), load_world("grid:n=5,seed=1,structure_j=50")
    diff = heavy.true_energy(CONFIG) - plain.true_energy(CONFIG)
    np.testing.assert_allclose(diff, np.where(plain.shelter > 0, 50.0, 0.0), atol=1e-9)
    with pytest.raises(Exception, match="structure_j"):
        load_world("grid:n=5,seed=1,structure_j=-1")


def test_sigma_scale_scales_unknown_sigma_and_keeps_means() -> None:
    g = load_world("grid:n=5,seed=1").graph
    base = PaperBelief(g, np.random.default_rng(3))
    half = PaperBelief(g, np.random.default_rng(3), sigma_scale=0.5)
    for b in (base, half):  # enough measurements for the regression, one edge known
        for i in range(25):
            b.update(CONFIG, [i % 10], [900.0 + i])
    mu0, var0 = base.moments_for(CONFIG)
    mu1, var1 = half.moments_for(CONFIG)
    np.testing.assert_allclose(mu1, mu0)
    np.testing.assert_allclose(var1, 0.25 * var0, rtol=1e-12)
    assert (var0 == 0).sum() >= 1 and ((var0 == 0) == (var1 == 0)).all()
    with pytest.raises(ParameterError):
        PaperBelief(g, np.random.default_rng(3), sigma_scale=0.0)


@pytest.fixture
def variants() -> object:
    """The study's belief variants, registered for one test and removed after it."""
    from dronerange.belief import BELIEF_REGISTRY

    fresh = [i for i in (*sens.BELIEF_VARIANTS, "literal") if i not in BELIEF_REGISTRY]
    sens.ensure_variants()
    yield
    for id in fresh:
        BELIEF_REGISTRY.unregister(id)


def test_variants_are_not_registered_on_import() -> None:
    from dronerange.belief import BELIEF_REGISTRY

    assert not any(i in BELIEF_REGISTRY for i in sens.BELIEF_VARIANTS)


def test_belief_variants_carry_their_options(variants: object) -> None:
    g = SQUARE
    assert make_belief("paper-c1-0.5", g, np.random.default_rng(0)).c1 == 0.5
    assert make_belief("paper-c2-0.05", g, np.random.default_rng(0)).c2 == 0.05
    assert make_belief("paper-sigma0.5", g, np.random.default_rng(0)).sigma_scale == 0.5


def test_study_jobs_survive_pickling(variants: object) -> None:
    import pickle

    job = sens.study_jobs(sens.study_profile("smoke"),
                          sens.select_settings("sigma-x0.5"))["sigma-x0.5"][0]
    back = pickle.loads(pickle.dumps(job))
    assert type(back) is sens.StudyJob and back == job and back.key == job.key
    assert back.settings.belief == "paper-sigma0.5"


def test_study_jobs_cover_settings_and_drop_random_maps_for_small_grids(
        variants: object) -> None:
    profile = sens.study_profile("smoke")
    chosen = sens.select_settings("small-grid-n8,noise-0.1")
    assert [s.id for s in chosen] == ["baseline", "small-grid-n8", "noise-0.1"]
    jobs = sens.study_jobs(profile, chosen)
    per_map = len(profile.seeds) * len(sens.STRATEGIES) * len(sens.ALPHAS)
    assert len(jobs["baseline"]) == 2 * per_map
    assert len(jobs["small-grid-n8"]) == per_map  # the random map is left out
    assert all(j.map_spec.startswith("grid:n=8,") for j in jobs["small-grid-n8"])
    assert all("noise=0.1" in j.map_spec for j in jobs["noise-0.1"])
    with pytest.raises(ParameterError, match="unknown"):
        sens.select_settings("nope")
    with pytest.raises(ParameterError):
        sens.study_profile("huge")


def _final(setting: str, recall: list[float]) -> pd.DataFrame:
    return pd.DataFrame({"setting": setting, "strategy": "frontier", "alpha": 0.0,
                         "kind": "grid", "map_seed": [1, 1, 2],
                         "seed": [1, 2, 1], "recall": recall})


def test_paired_difference_by_hand() -> None:
    final = pd.concat([_final("baseline", [0.5, 0.6, 0.7]), _final("x", [0.6, 0.8, 0.7]),
                       _final("y", [0.9, 0.9, 0.9]).iloc[:2]])
    m, h, n = sens.paired_difference(final, "x", "recall", "frontier", 0.0)
    assert (round(m, 12), n) == (0.1, 3)  # differences 0.1, 0.2 (map 1), 0.0 (map 2)
    # clustered by map: scores (0.1-0.1)+(0.2-0.1) = 0.1 and -0.1; CR1 variance
    # 2/1 * (0.1^2 + 0.1^2) / 3^2, Student-t on 1 degree of freedom
    assert h == pytest.approx(12.706205 * np.sqrt(2 * 0.02 / 9), rel=1e-5)
    m, _, n = sens.paired_difference(final, "y", "recall", "frontier", 0.0)
    assert n == 2 and m == pytest.approx(0.35)  # only the runs both settings have


def test_claims_md_lists_claims_held_nowhere_before_and_after_holm(
        monkeypatch: pytest.MonkeyPatch) -> None:
    from dronerange.experiments.report._claims import Claim, Verdict
    from dronerange.experiments.stats import Effect

    e = Effect(0.0, 1.0, 9.0, 20, 10)

    def claim(name: str, p: float) -> Claim:
        return Claim(name, name, "figure", {"pooled": Verdict(e, p, "")})

    # four tests; Holm multiplies the smallest p by 4, the next by 3, ...
    ps = {"baseline": {"A": 0.001, "B": 0.5, "C": 0.02}, "x": {"A": 0.9, "B": 0.6, "C": 0.7}}
    monkeypatch.setattr(sens, "claims_under",
                        lambda final, sid: [claim(n, p) for n, p in ps[sid].items()])
    settings = (*sens.select_settings("small-grid-n8")[:1], sens.Setting("x", "test setting"))
    text = "\n".join(sens.claims_md(pd.DataFrame(), settings))
    assert "| A | holds | no |" in text and "| B | no | no |" in text
    assert "| C | holds; no after Holm | no |" in text  # 0.02 * 5 = 0.1 after Holm
    assert "6 tests: 2 hold before Holm's correction over the whole grid, 1 after it" in text
    assert "**Under no setting:** B; C." in text and "**Under every setting:** none." in text
    assert "**Only under some settings:** A (baseline)." in text


def test_literal_belief_recovers_a_linear_energy(variants: object) -> None:
    """Energies exactly linear in (1, l, s, d, L, theta): the literal fit finds them."""
    from dronerange.belief.buckets import CENTRES, bucket_of

    g = load_world("random:n=40,k=4,seed=1").graph  # lengths vary (a grid's are all 100 m)
    belief = make_belief("literal", g, np.random.default_rng(0))
    truth = np.array([100.0, 50.0, 3.0, 0.2, 10.0, 0.1])
    rng = np.random.default_rng(1)
    for _ in range(40):
        config = Configuration(float(rng.uniform(0, 1)), float(rng.uniform(0, 10)),
                               float(rng.uniform(0, 360)))
        edges = rng.choice(g.n_edges, size=5, replace=False)
        belief.update(config, edges, belief.literal_features(config, edges) @ truth)
    coef, sigma = belief.literal_fit()
    np.testing.assert_allclose(coef, truth, rtol=0.05, atol=0.05)
    bucket = bucket_of(Configuration(0.5, 5.0, 100.0))
    payload, speed, direction = CENTRES[bucket]
    expected = (truth[0] + truth[1] * payload + truth[2] * speed + truth[3] * direction
                + truth[4] * g.length_m + truth[5] * g.heading_deg)
    mean, model_sigma = belief.model(bucket)
    np.testing.assert_allclose(mean, expected, rtol=0.02)
    assert sigma < 0.02 * float(expected.mean()) and (model_sigma == sigma).all()
    with pytest.raises(Exception, match="same length"):
        belief.update(Configuration(0, 0, 0), [0, 1], [1.0])
    assert belief.literal_fit()[0] is coef  # a refused leg changes nothing (same version)


@pytest.mark.parametrize("bad", ["--settings=nope", "--profile=huge", "--section=x.txt"])
def test_command_refuses_bad_options_before_any_job(bad: str, tmp_path, capsys,  # type: ignore[no-untyped-def]
                                                    monkeypatch) -> None:
    import sys

    from dronerange.cli import main

    out = tmp_path / "study"
    monkeypatch.setattr(sys, "argv", ["dronerange", "reproduce", "sensitivity", bad,
                                      f"--out={out}", "--no-progress"])
    with pytest.raises(SystemExit) as exc:
        main()
    err = capsys.readouterr().err
    assert exc.value.code == 2 and err.startswith("error: ") and len(err.splitlines()) == 1
    assert not (out / "jobs").exists()


def test_notes_end_the_section_header(tmp_path, monkeypatch, variants) -> None:  # type: ignore[no-untyped-def]
    """``--note`` sentences follow the wall time in the header (an interrupted run says so)."""
    import sys

    from dronerange.cli import main

    out = tmp_path / "study"
    monkeypatch.setattr(sys, "argv", [
        "dronerange", "reproduce", "sensitivity", "--profile=smoke", "--settings=baseline",
        f"--out={out}", "--no-progress", "--workers=1", "--note=A first sweep was killed.",
        "--note=Its jobs were kept."])
    main()  # in this process: the fixture removes the variants the study registers
    header = (out / "sensitivity.md").read_text().splitlines()[2]
    assert header.startswith("Generated by `dronerange reproduce sensitivity --profile=smoke")
    assert header.endswith(". A first sweep was killed. Its jobs were kept.")
    assert header.index("Wall time of the study") < header.rindex("A first sweep")
