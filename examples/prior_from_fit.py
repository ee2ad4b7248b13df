"""A fit's uncertainty carried into P(success): the picture of docs/physics.md.

Calibrates Liu's model on three noisy synthetic flights (an uncertain fit), writes the
model file, loads a map under it twice -- ``physics=FIT.json`` and
``physics=FIT.json+prior`` (what ``simulate --physics FIT.json --prior-from-fit`` does)
-- and draws each destination's prior P(success) on the map and against the trip's
length. Long trips lose probability when the prior carries the fit's spread.

    python examples/prior_from_fit.py --out docs/prior_from_fit.png
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
from dataclasses import replace
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

from _flightlogs import write_logs
from dronerange.calibration import calibrate, read_logs
from dronerange.calibration.uncertainty import plot_prior_spread
from dronerange.configuration import Configuration
from dronerange.maps import load_world
from dronerange.physics.drones import M100
from dronerange.physics.models import model_to_file_dict

TRUTH = replace(M100.liu, k1=M100.liu.k1 * 1.08, c2=M100.liu.c2 * 0.95,
                c4=M100.liu.c4 * 1.1, c5=M100.liu.c5 * 0.9)


def main() -> None:
    """Fit, write, load twice, draw."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("out/prior_from_fit.png"))
    parser.add_argument("--map", default="random:n=200,size=8000,seed=1")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        write_logs(root / "logs", TRUTH, M100, flights=3, noise=0.1, seed=2)
        fit = calibrate(read_logs(root / "logs"), model="liu", drone=M100)
        path = root / "fit.json"
        path.write_text(json.dumps(model_to_file_dict(fit.model, **fit.file_extra())))
        spec = f"{args.map},drone=m100,physics={path}"
        plain, widened = load_world(spec), load_world(spec + "+prior")
        args.out.parent.mkdir(parents=True, exist_ok=True)
        numbers = plot_prior_spread(plain, widened, Configuration(0.5, 5.0, 90.0), args.out,
                                    spread=fit.prior_spread)
    print(f"fit on {len(fit.flights)} flights: held-out MAPE {fit.heldout_mape:.1%}, "
          f"prior spread {fit.prior_spread:.1%}, sigma x{widened.physics.prior_sigma_scale:.2f}")
    print(f"long trips (prior mean 60-100% of the budget): {numbers['long_trips']} of "
          f"{numbers['destinations']}; mean P(success) {numbers['mean_p_long_plain']:.3f} "
          f"-> {numbers['mean_p_long_widened']:.3f} with --prior-from-fit")
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
