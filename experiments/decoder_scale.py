"""The CVAE decoder's standard deviation in metres, per dataset (docs/reproduction.md).

The decoder is Gaussian with a fixed variance beta * d_g / (2 * d_z) in *standardised* goal
units (gcrsl.labels.vae), so its width in metres is that standard deviation times the dataset's
goal standard deviation, axis by axis: the larger the maze, the wider the density the VAE
can express around a goal, in metres and in maze cells.

    python -m experiments.decoder_scale            # 10^6-transition datasets, seed 0
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

from gcrsl.collect import collected_dataset
from gcrsl.datasets import COLLECTABLE
from gcrsl.files import atomic_write_json
from gcrsl.labels import VAEConfig, vae_stats
from gcrsl.mazes import get_task

RESULT = Path(__file__).resolve().parent / "results" / "decoder_scale.json"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--transitions", type=int, default=1_000_000)
    args = parser.parse_args()
    config = VAEConfig()
    sigma = math.sqrt(config.decoder_variance)
    rows = {}
    for name in COLLECTABLE:
        _, data = collected_dataset(name, args.transitions, 0)
        goal_std = vae_stats(data)["goal_std"]
        cell = get_task(name).scale
        metres = [float(sigma * s) for s in goal_std]
        rows[name] = {
            "goal_std_m": [float(s) for s in goal_std],
            "decoder_sigma_m": metres,
            "decoder_sigma_cells": [m / cell for m in metres],
            "cell_m": cell,
        }
        print(
            f"{name}: goal std {goal_std[0]:.2f}, {goal_std[1]:.2f} m -> decoder sigma "
            f"{metres[0]:.2f}, {metres[1]:.2f} m ({metres[0] / cell:.2f}, {metres[1] / cell:.2f} "
            f"cells of {cell:g} m)"
        )
    payload = {
        "decoder_sigma_standardised": sigma,
        "beta": config.beta,
        "latent_dim": config.latent_dim,
        "transitions": args.transitions,
        "datasets": rows,
    }
    print(f"wrote {atomic_write_json(RESULT, payload)}")


if __name__ == "__main__":
    main()
