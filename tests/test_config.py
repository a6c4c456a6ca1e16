import pytest

from gcrsl.config import TrainConfig
from gcrsl.labels import VAEConfig


def test_paper_defaults_are_filled_per_dataset_and_algorithm():
    c = TrainConfig(algo="gcreinsl-rvs", dataset="pointmaze-large").resolved()
    assert (c.m, c.steps, c.lr, c.context, c.hidden_dim) == (0.999, 50_000, 2e-4, None, 1024)
    assert c.eval_every == 5_000 and c.vae.samples == 500
    d = TrainConfig(algo="gcreinsl-dt", dataset="pointmaze-umaze").resolved()
    assert (d.m, d.steps, d.context, d.embed_dim, d.warmup_steps) == (0.99, 50_000, 10, 128, 1000)
    r = TrainConfig(algo="rvs", dataset="pointmaze-medium", augment="tgda").resolved()
    assert (r.m, r.lr, r.steps, r.tgda_clusters, r.vae) == (None, 1e-3, 30_000, 40, None)


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"algo": "bc"}, "algo='bc' is not one of rvs, dt, gcreinsl-rvs, gcreinsl-dt"),
        ({"dataset": "pointmaze-huge"}, "dataset='pointmaze-huge' is not one of pointmaze-umaze"),
        ({"algo": "gcreinsl-rvs", "m": 1.0}, "m must be in (0, 1), got 1.0"),
        ({"algo": "gcreinsl-rvs", "m": 0.0}, "m must be in (0, 1), got 0.0"),
        ({"algo": "rvs", "m": 0.9}, "m applies to gcreinsl-rvs and gcreinsl-dt, not rvs"),
        ({"algo": "dt", "context": 1}, "context must be >= 2, got 1"),
        ({"algo": "rvs", "context": 5}, "context applies to dt and gcreinsl-dt, not rvs"),
        ({"steps": 0}, "steps must be an integer > 0, got 0"),
        ({"steps": 2.5}, "steps must be an integer > 0, got 2.5"),
        ({"lr": "fast"}, "lr must be a number, got 'fast'"),
        ({"augment": "mixup"}, "augment='mixup' is not one of none, sgda, tgda"),
        ({"vae": VAEConfig(augment="mix")}, "vae.augment='mix' is not one of none, sgda, tgda"),
        ({"vae": VAEConfig(augmented_goals=0)}, "vae.augmented_goals must be >= 1, got 0"),
        ({"vae": VAEConfig(samples=0)}, "vae.samples (L) must be >= 1, got 0"),
        ({"seed": -1}, "seed must be >= 0, got -1"),
    ],
)
def test_bad_values_fail_before_any_compute_with_a_message(kwargs, message):
    base = {"algo": "gcreinsl-rvs", "dataset": "pointmaze-umaze"}
    with pytest.raises(ValueError) as err:
        TrainConfig(**{**base, **kwargs})
    assert message in str(err.value)


def test_round_trip_through_dict_and_flat_params():
    c = TrainConfig(
        algo="gcreinsl-dt",
        dataset="pointmaze-medium",
        m=0.9,
        context=20,
        vae=VAEConfig(samples=100),
    ).resolved()
    assert TrainConfig.from_dict(c.to_dict()) == c
    params = c.to_params()
    assert params["vae.samples"] == 100 and params["context"] == 20 and "vae" not in params
    assert TrainConfig.from_dict(params) == c
    assert c.diff(TrainConfig.from_dict({**params, "m": 0.99})) == {"m": (0.9, 0.99)}


def test_unknown_keys_are_rejected():
    with pytest.raises(ValueError, match=r"unknown config keys \['colour'\]"):
        TrainConfig.from_dict({"algo": "rvs", "dataset": "pointmaze-umaze", "colour": 1})
    with pytest.raises(ValueError, match=r"unknown vae keys \['depth'\]"):
        TrainConfig.from_dict({"algo": "rvs", "dataset": "pointmaze-umaze", "vae.depth": 3})


def test_gcreinsl_augmentation_is_part_of_its_label_config():
    cfg = TrainConfig(algo="gcreinsl-rvs", dataset="pointmaze-medium", augment="tgda").resolved()
    assert (cfg.vae.augment, cfg.vae.tgda_clusters, cfg.vae.tgda_features) == ("tgda", 40, "state")
    assert cfg.vae.goal_columns == 2
    dt = TrainConfig(algo="gcreinsl-dt", dataset="pointmaze-umaze", augment="sgda").resolved()
    assert (dt.vae.augment, dt.vae.tgda_clusters, dt.vae.tgda_features) == ("sgda", None, "xy")
    plain = TrainConfig(algo="gcreinsl-rvs", dataset="pointmaze-medium", augment="none").resolved()
    assert plain.vae.augment == "none" and plain.vae.goal_columns == 1


def test_gcreinsl_defaults_to_labelled_tgda_and_clamped_q_the_baselines_to_neither():
    gcr = TrainConfig(algo="gcreinsl-rvs", dataset="pointmaze-umaze").resolved()
    assert (gcr.augment, gcr.vae.augment, gcr.q_condition) == ("tgda", "tgda", "clamp")
    assert gcr.tgda_clusters == 20 and gcr.vae.goal_columns == 2
    dt = TrainConfig(algo="gcreinsl-dt", dataset="pointmaze-medium").resolved()
    assert (dt.augment, dt.vae.tgda_features, dt.q_condition) == ("tgda", "xy", "clamp")
    for algo in ("rvs", "dt"):
        base = TrainConfig(algo=algo, dataset="pointmaze-umaze").resolved()
        assert (base.augment, base.q_condition, base.tgda_clusters) == ("none", None, None)
    # explicit choices stay, and a resolved config resolves to itself
    raw = TrainConfig(algo="gcreinsl-rvs", dataset="pointmaze-umaze", augment="sgda",
                      q_condition="raw").resolved()  # fmt: skip
    assert (raw.augment, raw.q_condition) == ("sgda", "raw") and raw.resolved() == raw
    assert gcr.resolved() == gcr
