"""Device and precision: names are validated, CUDA is refused cleanly without a GPU, and
each precision's numbers are pinned (deterministic, and bf16 close to fp32)."""

import numpy as np
import pytest
import torch

import gcrsl.compute
from gcrsl.algos import build_algorithm
from gcrsl.compute import autocast, native_bf16, resolve_device, resolve_precision
from gcrsl.config import TrainConfig
from gcrsl.datasets import load_dataset
from gcrsl.labels import VAEConfig, estimate_log_density, label_key, train_vae


def test_device_names():
    assert resolve_device("cpu") == torch.device("cpu")
    assert resolve_device("auto").type == ("cuda" if torch.cuda.is_available() else "cpu")
    with pytest.raises(ValueError, match="device='tpu' is not one of auto, cpu, cuda"):
        resolve_device("tpu")


@pytest.mark.skipif(torch.cuda.is_available(), reason="this machine has a GPU")
def test_cuda_without_a_gpu_is_a_one_line_error():
    with pytest.raises(ValueError, match="device='cuda' but this torch sees no GPU"):
        resolve_device("cuda")


def test_autocast_runs_matmuls_in_bf16_only_when_asked():
    a = torch.randn(8, 8)
    cpu = torch.device("cpu")
    with autocast(cpu, "fp32"):
        assert (a @ a).dtype == torch.float32
    with autocast(cpu, "bf16"):
        assert (a @ a).dtype == torch.bfloat16
    with (
        pytest.raises(ValueError, match="precision='fp16' is not one of auto, fp32, bf16"),
        autocast(cpu, "fp16"),
    ):
        pass


@pytest.mark.parametrize("native", [True, False])
def test_auto_precision_resolves_by_the_hardware_and_runs_record_the_result(monkeypatch, native):
    """auto is bf16 where the device has native bf16 matmuls and fp32 elsewhere; a resolved
    config, the one a run records and keys its label set by, never says auto."""
    monkeypatch.setattr(gcrsl.compute, "native_bf16", lambda device: native)
    expected = "bf16" if native else "fp32"
    assert resolve_precision("auto", "cpu") == expected
    assert resolve_precision("fp32", "cpu") == "fp32"  # an explicit name is kept
    cfg = TrainConfig(algo="gcreinsl-rvs", dataset="pointmaze-umaze", device="cpu").resolved()
    # the label estimator stays fp32 unless asked (its paired check is not settled)
    assert (cfg.precision, cfg.vae.precision, cfg.vae.label_precision) == (
        expected,
        expected,
        "fp32",
    )
    labels_auto = TrainConfig(
        algo="gcreinsl-rvs",
        dataset="pointmaze-umaze",
        device="cpu",
        vae=VAEConfig(label_precision="auto"),
    ).resolved()
    assert labels_auto.vae.label_precision == expected
    assert cfg.resolved() == cfg
    a = torch.randn(8, 8)
    with autocast(torch.device("cpu"), "auto"):
        assert (a @ a).dtype == (torch.bfloat16 if native else torch.float32)
    assert label_key("0" * 64, VAEConfig(label_precision="auto"), 0) == label_key(
        "0" * 64, VAEConfig(precision=expected, label_precision=expected), 0
    )


def test_this_machine_resolves_auto_to_bf16_where_torch_sees_amx():
    has_amx = torch.cpu._is_amx_tile_supported() or torch.cpu._is_avx512_bf16_supported()
    assert resolve_precision("auto", "cpu") == ("bf16" if has_amx else "fp32")
    assert resolve_precision("auto", "cuda") == "bf16"  # by name, without a GPU in sight


@pytest.mark.parametrize(
    ("amx", "avx512_bf16", "capability", "expected"),
    [
        (True, True, "AVX512", "amx"),
        (False, True, "AVX512", "avx512bf16"),
        (False, False, "AVX2", "avx2"),
        (False, False, "AVX512", "avx512"),
    ],
)
def test_cpu_identity_tells_cpus_of_one_name_apart_by_their_matmul_hardware(
    monkeypatch, amx, avx512_bf16, capability, expected
):
    """Two CPUs that /proc/cpuinfo both names "AMD EPYC" (AVX2-only Zen 3 and AVX512-BF16
    family 26) get different identities, so a sweep's estimate uses each one's own costs
    (benchmarks/results/cpus/<identity>/), and native bf16 follows the same probe."""
    from sweeps.budget import cpu_results_dir

    monkeypatch.setattr(torch.cpu, "_is_amx_tile_supported", lambda: amx, raising=False)
    monkeypatch.setattr(torch.cpu, "_is_avx512_bf16_supported", lambda: avx512_bf16, raising=False)
    monkeypatch.setattr(torch.backends.cpu, "get_cpu_capability", lambda: capability)
    assert gcrsl.compute.matmul_class() == expected
    assert native_bf16(torch.device("cpu")) == (expected in ("amx", "avx512bf16"))
    info = "processor\t: 0\ncpu family\t: 26\nmodel name\t: AMD EPYC\nflags\t\t: fpu\n"
    assert gcrsl.compute.cpu_name(info) == "AMD EPYC"
    assert gcrsl.compute.cpu_name("processor\t: 0\n") == "unknown"
    gcrsl.compute.cpu_model.cache_clear()
    try:
        assert gcrsl.compute.cpu_model().endswith(f" ({expected})")
    finally:
        gcrsl.compute.cpu_model.cache_clear()
    assert cpu_results_dir("AMD EPYC (avx2)").name == "amd-epyc-avx2"
    assert cpu_results_dir("AMD EPYC (avx512bf16)").name == "amd-epyc-avx512bf16"


def test_the_committed_per_cpu_costs_are_filed_under_the_identity_they_record():
    """Every benchmarks/results/cpus/<dir>/ record says it was measured on the CPU whose
    identity makes <dir>: a result filed under another CPU's name would price its sweeps."""
    import json

    from sweeps.budget import CPU_RESULTS, RESULTS, cpu_slug

    folders = sorted((RESULTS / CPU_RESULTS).iterdir())
    assert {f.name for f in folders} >= {"amd-epyc-avx2", "amd-epyc-avx512bf16"}
    for folder in folders:
        for path in folder.glob("*.json"):
            cpu = json.loads(path.read_text())["machine"]["cpu"]
            assert cpu_slug(cpu) == folder.name, (path, cpu)


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"precision": "fp16"}, "precision='fp16' is not one of auto, fp32, bf16"),
        ({"device": "gpu"}, "device='gpu' is not one of auto, cpu, cuda"),
        ({"vae": VAEConfig(precision="half")}, "vae.precision='half' is not one of auto, fp32"),
        ({"vae": VAEConfig(label_precision="x")}, "vae.label_precision='x' is not one of"),
        ({"vae": VAEConfig(seed=-1)}, "vae.seed must be an integer >= 0 or None, got -1"),
    ],
)
def test_bad_device_and_precision_values(kwargs, message):
    with pytest.raises(ValueError) as err:
        TrainConfig(algo="gcreinsl-rvs", dataset="pointmaze-umaze", **kwargs)
    assert message in str(err.value)


def _updates(config: TrainConfig, data, n: int = 30) -> list[float]:
    torch.manual_seed(0)
    algo = build_algorithm(config.resolved(), data, None, "cpu")
    rng = np.random.default_rng(0)
    return [algo.update(algo.sample(rng))["train/loss"] for _ in range(n)]


def test_each_precision_is_deterministic_and_bf16_tracks_fp32(small_datasets):
    data = load_dataset(small_datasets["pointmaze-umaze"])
    base = {"algo": "rvs", "dataset": "pointmaze-umaze", "hidden_dim": 128, "batch_size": 64}
    fp32 = _updates(TrainConfig(**base, precision="fp32"), data)
    bf16 = _updates(TrainConfig(**base, precision="bf16"), data)
    assert fp32 == _updates(TrainConfig(**base, precision="fp32"), data)
    assert bf16 == _updates(TrainConfig(**base, precision="bf16"), data)
    assert bf16 != fp32  # bf16 really ran
    # the same descent: every loss within 5 % of the fp32 run's
    np.testing.assert_allclose(bf16, fp32, rtol=0.05)


def test_bf16_policy_inference_returns_float32_actions(small_datasets):
    data = load_dataset(small_datasets["pointmaze-umaze"])
    cfg = TrainConfig(algo="rvs", dataset="pointmaze-umaze", hidden_dim=32, precision="bf16")
    algo = build_algorithm(cfg.resolved(), data, None, "cpu")
    with algo.evaluating():
        actions = algo.policy()(data.observations[:5], data.next_achieved_goals[:5])
    assert actions.dtype == np.float32 and actions.shape == (5, 2)


def test_bf16_labels_track_fp32_labels(small_datasets):
    """The estimator in bf16 ranks and scores (s, a, g) like the fp32 one (benchmarks.label_speed
    measures the same at full size)."""
    data = load_dataset(small_datasets["pointmaze-umaze"])
    model, _ = train_vae(data, VAEConfig(width=64, steps=300), seed=0)
    rng = np.random.default_rng(0)
    rows = rng.integers(len(data), size=500)
    goals = np.minimum(rows + rng.integers(0, 30, size=500), data.row_episode_end[rows] - 1)
    estimates = {}
    for precision in ("fp32", "bf16"):
        model.config = VAEConfig(width=64, steps=300, label_precision=precision)
        estimates[precision] = estimate_log_density(model, data, rows, goals, 64, seed=1)
    delta = np.abs(estimates["bf16"] - estimates["fp32"])
    assert 0 < delta.mean() < 0.05
    assert np.corrcoef(estimates["bf16"], estimates["fp32"])[0, 1] > 0.999


NATIVE_BF16 = native_bf16(torch.device("cpu"))
needs_native_bf16 = pytest.mark.skipif(
    not NATIVE_BF16, reason="oneDNN's bf16 primitives need a CPU with AMX or AVX512-BF16"
)


def test_the_fused_bf16_decoder_is_used_only_where_the_cpu_has_native_bf16():
    """Elsewhere oneDNN cannot build its bf16 primitive (a RuntimeError mid-estimate on an
    AVX2-only CPU), so the plain bf16 path runs there."""
    from gcrsl.labels import vae as cvae

    assert (cvae._FUSED_LINEAR is not None) == NATIVE_BF16  # this project's wheels have oneDNN


@needs_native_bf16
def test_fused_bf16_decoder_matches_the_plain_bf16_decoder(small_datasets, monkeypatch):
    """The oneDNN path (one-hot first layer, fused ReLUs) computes the same function as the
    element-wise bf16 path, to bf16 rounding, and is what a CPU bf16 estimate runs."""
    from gcrsl.labels import vae as cvae

    assert cvae._FUSED_LINEAR is not None  # this project's CPU wheels have oneDNN
    data = load_dataset(small_datasets["pointmaze-umaze"])
    model, _ = train_vae(data, VAEConfig(width=64, steps=300, label_precision="bf16"), seed=0)
    rng = np.random.default_rng(0)
    rows = rng.integers(len(data), size=300)
    goals = np.minimum(rows + rng.integers(0, 30, size=300), data.row_episode_end[rows] - 1)
    fused = estimate_log_density(model, data, rows, goals, 64, seed=1)
    monkeypatch.setattr(cvae, "_FUSED_LINEAR", None)
    plain = estimate_log_density(model, data, rows, goals, 64, seed=1)
    model.config = VAEConfig(width=64, steps=300, label_precision="fp32")
    exact = estimate_log_density(model, data, rows, goals, 64, seed=1)
    assert not np.array_equal(fused, plain)  # a different kernel ran
    assert np.abs(fused - plain).max() < 0.02
    # rounding once after an fp32 accumulation is no worse than the element-wise path's
    assert np.abs(fused - exact).mean() <= np.abs(plain - exact).mean() * 1.5


@needs_native_bf16
def test_fused_bf16_decoder_takes_many_labels_in_groups(small_datasets, monkeypatch):
    """A direct log_prob over many labels (a density grid, say) must not build the one-hot
    block for all of them at once: 64 samples x 6,000 labels would be (64, 6000, 6000), 4.6
    GB in bf16. The groups give what one group per label gives."""
    from gcrsl.labels import vae as cvae

    data = load_dataset(small_datasets["pointmaze-umaze"])
    model, _ = train_vae(data, VAEConfig(width=32, steps=50, label_precision="bf16"), seed=0)
    cond = torch.randn(6000, 6)
    goal = torch.randn(6000, 2)
    sizes, one_hot = [], cvae._one_hot
    monkeypatch.setattr(cvae, "_one_hot", lambda n, dev: sizes.append(n) or one_hot(n, dev))
    many = model.log_prob(cond, goal, 64, torch.Generator().manual_seed(0))
    assert max(sizes) ** 2 * 64 <= cvae.FUSED_ONE_HOT_ELEMENTS  # 724 labels per group
    monkeypatch.setattr(cvae, "FUSED_ONE_HOT_ELEMENTS", 64)  # one label per group
    one_each = model.log_prob(cond, goal, 64, torch.Generator().manual_seed(0))
    assert many.shape == (6000,) and torch.isfinite(many).all()
    torch.testing.assert_close(many, one_each, rtol=1e-5, atol=1e-5)  # fp32 summation order


def test_flush_denormal_computes_subnormal_floats_as_zero_inside_only():
    from gcrsl.compute import flush_denormal

    tiny = torch.tensor([1e-40], dtype=torch.float32)  # subnormal in fp32
    assert (tiny * 1.0).item() != 0.0
    with flush_denormal(True):
        assert (tiny * 1.0).item() == 0.0
    assert (tiny * 1.0).item() != 0.0  # torch's default again
    with flush_denormal(False):
        assert (tiny * 1.0).item() != 0.0
    with pytest.raises(ValueError, match="flush_denormal must be true or false, got 'no'"):
        TrainConfig(algo="rvs", dataset="pointmaze-umaze", flush_denormal="no")
