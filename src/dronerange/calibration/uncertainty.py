"""What a fit's uncertainty does to P(success): the prior's trips, with and without its spread.

Before a base has flown anything, every decision rests on the prior. With
``physics=FIT.json`` the prior's sigma is ``k L / sqrt(12)``; with
``physics=FIT.json+prior`` (``simulate --prior-from-fit``) it is widened by the fit's
predictive spread (:mod:`dronerange.physics.fitprior`). :func:`prior_success` gives each
destination's P(success) of its mean-shortest trip under a fresh prior;
:func:`plot_prior_spread` draws both on the map and against the trip's length: short
trips stay near P = 1, long ones near the budget lose probability as sigma grows.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from dronerange.belief import make_belief
from dronerange.configuration import Configuration
from dronerange.graph import FloatArray
from dronerange.maps import World
from dronerange.physics.noise import prior_scale
from dronerange.planning.probability import success_probability
from dronerange.planning.trees import trip_jobs

LONG_TRIP_SHARE = 0.6  # "long": a prior mean of 60-100% of the budget (feasible, but near it)


def prior_success(world: World, config: Configuration, *, seed: int = 0
                  ) -> tuple[FloatArray, FloatArray]:
    """Per node: the prior's mean trip energy (J) and P(success) of its mean-shortest trip.

    The prior is drawn from ``seed`` as a run's would be (the same ``r`` whatever the
    sigma); the base gets ``nan``.
    """
    belief = make_belief("paper", world.graph, np.random.default_rng(seed), **prior_scale(world))
    out, back = world.kernel.trees(trip_jobs(belief, config))
    mean = out.dist + back.dist
    p = success_probability(mean, out.variance + back.variance, world.budget_for(config))
    p = np.asarray(p, dtype=np.float64)
    base = int(np.argmin(out.dist))
    mean[base] = p[base] = np.nan
    return mean, p


def plot_prior_spread(plain: World, widened: World, config: Configuration, out: Path, *,
                      seed: int = 0, spread: float | None = None) -> dict[str, Any]:
    """A figure of P(success) under both priors; the mean P of the long trips under each."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    mean, p_plain = prior_success(plain, config, seed=seed)
    _, p_wide = prior_success(widened, config, seed=seed)
    g = plain.graph
    fig, axes = plt.subplots(1, 3, figsize=(15, 4.8), constrained_layout=True)
    for ax, p, title in ((axes[0], p_plain, "prior from the fit's constants"),
                         (axes[1], p_wide, "--prior-from-fit (sigma widened)")):
        ax.plot(np.column_stack([g.x[g.tail], g.x[g.head]]).T,
                np.column_stack([g.y[g.tail], g.y[g.head]]).T, color="0.85", lw=0.5,
                zorder=0)
        dots = ax.scatter(g.x, g.y, c=p, cmap="viridis", vmin=0, vmax=1, s=14, zorder=1)
        base = int(np.flatnonzero(np.isnan(p))[0])
        ax.scatter(g.x[base], g.y[base], marker="*", s=160, c="#D55E00", zorder=2)
        ax.set_title(title)
        ax.set_aspect("equal")
        ax.set_xticks([])
        ax.set_yticks([])
    fig.colorbar(dots, ax=axes[:2], shrink=0.8, label="P(success) of the mean-shortest trip")
    budget = plain.budget_for(config)
    order = np.argsort(mean)
    keep = order[~np.isnan(mean[order])]
    axes[2].plot(mean[keep] / budget, p_plain[keep], ".", color="#0072B2", ms=4,
                 label="fit's constants")
    axes[2].plot(mean[keep] / budget, p_wide[keep], ".", color="#D55E00", ms=4,
                 label="widened by the fit's spread" + ("" if spread is None
                                                          else f" ({spread:.1%})"))
    axes[2].axvline(1.0, color="0.5", lw=0.8)
    axes[2].set_xlabel("prior mean trip energy / budget")
    axes[2].set_ylabel("P(success)")
    axes[2].legend(loc="center left")
    axes[2].set_title(f"payload {config.payload_kg:g} kg, wind {config.wind_speed:g} m/s")
    fig.savefig(out, dpi=110)
    plt.close(fig)
    ratio = np.where(np.isnan(mean), np.inf, mean / budget)
    long = (ratio >= LONG_TRIP_SHARE) & (ratio <= 1.0)
    return {"destinations": int(np.sum(~np.isnan(mean))), "long_trips": int(long.sum()),
            "mean_p_long_plain": float(np.mean(p_plain[long])) if long.any() else None,
            "mean_p_long_widened": float(np.mean(p_wide[long])) if long.any() else None}
