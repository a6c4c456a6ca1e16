"""The swept parameter: its name on the report's x axis, the config key it sets, its type.

MLflow holds a run's swept value as text (tag gcrsl.swept_value, and its config key's
param); `parse_value` reads it back by the type of that TrainConfig field. A sweep over
methods or a searcher's trials has no config key: its values are labels, read as text.
Light on purpose (no torch): reports read records with it.
"""

from __future__ import annotations

SweptValue = int | float | str | None

# x-axis name -> (the TrainConfig key it sets, that field's type; tests/test_sweep_keys.py
# checks them against TrainConfig)
SWEPT_KEYS: dict[str, tuple[str, type]] = {
    "m": ("m", float),
    "K": ("context", int),
    "L": ("vae.samples", int),
}


def config_key(swept: str) -> str:
    """The TrainConfig key ('vae.x' for the VAE config's) that the swept parameter sets."""
    return SWEPT_KEYS[swept][0]


def parse_value(swept: str, text: str | None) -> SweptValue:
    """A recorded swept value, as the type of its config field ("0.9" -> 0.9 for m); text
    for a parameter that is no config key (a method, a trial). None, or "None" for a
    config key (a reference run's m param), is None."""
    if text is None:
        return None
    if swept not in SWEPT_KEYS:
        return text
    if text == "None":
        return None
    return SWEPT_KEYS[swept][1](text)
