"""The MCN and every variant of the paper's studies: shapes, weight sharing, dedup == naive."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import torch

from drivelog.errors import TrainError
from drivelog.model.config import (
    PRESETS,
    MCNConfig,
    conv3d_time_steps,
    model_preset,
    parse_memory,
    pooled_size,
)
from drivelog.model.distances import distance, memory_layer
from drivelog.model.mcn import MCN, build_model, scale_frames
from drivelog.train.config import TrainConfig
from tests.train.mcn_batches import SyntheticPairs, tiny_config

torch.set_num_threads(1)


def _frames(n: int, config: MCNConfig, seed: int = 0) -> torch.Tensor:
    rng = np.random.default_rng(seed)
    shape = (n, config.channels, config.height, config.width)
    return torch.from_numpy(rng.integers(0, 256, shape, dtype=np.uint8))


def _windows(config: MCNConfig, batch: int = 3) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Distinct frames and overlapping window indexes, as a PairBatch holds them."""
    frames = _frames(config.window + 6, config)
    ref = torch.stack([torch.arange(k, k + config.window) for k in range(batch)])
    test = torch.stack([torch.arange(k + 3, k + 3 + config.window) for k in range(batch)])
    return frames, ref, test


# --- the paper's model -----------------------------------------------------------------------


def test_the_paper_model_has_the_spec_shapes() -> None:
    config = MCNConfig()
    assert [pooled_size(47, n) for n in range(5)] == [47, 24, 12, 6, 3]
    assert [pooled_size(84, n) for n in range(5)] == [84, 42, 21, 11, 6]
    assert config.conv_features == 3 * 6 * 64 == 1152
    assert config.memory_features == 20  # a 10x10 L1 and a 10x10 L2 matrix, read by row
    model = build_model(config, seed=0).eval()
    conv = [m for m in model.extractor.modules() if isinstance(m, torch.nn.Conv2d)]
    assert [(c.in_channels, c.out_channels, c.kernel_size) for c in conv] == [
        (6, 64, (3, 3)),
        (64, 64, (3, 3)),
        (64, 64, (3, 3)),
        (64, 64, (3, 3)),
    ]
    lstm = model.differentiator.rnn  # type: ignore[union-attr]
    assert isinstance(lstm, torch.nn.LSTM)
    assert (lstm.input_size, lstm.hidden_size) == (20, 10)
    frames = _frames(4, config)
    with torch.no_grad():
        assert model.embed(frames).shape == (4, 50)
        blocks = model.extractor.blocks(scale_frames(frames))  # type: ignore[operator]
    assert blocks.shape == (4, 64, 3, 6)


def test_uint8_is_scaled_inside_the_model() -> None:
    config = tiny_config()
    model = build_model(config, seed=0).eval()
    frames = _frames(3, config)
    with torch.no_grad():
        from_uint8 = model.embed(frames)
        from_float = model.embed(frames.float() / 255.0)
    torch.testing.assert_close(from_uint8, from_float)
    with pytest.raises(TrainError, match="uint8 or floating point"):
        model.embed(frames.to(torch.int32))


# --- every variant ---------------------------------------------------------------------------

VARIANTS: dict[str, MCNConfig] = {
    **{f"preset-{name}": tiny_config(**PRESETS[name]) for name in PRESETS},
    "layers-5": tiny_config(layers=3),
    "layers-6": tiny_config(layers=4),
    "kernel-4": tiny_config(kernel=4),
    "kernel-5": tiny_config(kernel=5),
    "filters-32": tiny_config(filters=4),
    "filters-128": tiny_config(filters=16),
    "embedding-25": tiny_config(embedding=4),
    "embedding-100": tiny_config(embedding=16),
    "large-image": tiny_config(height=32, width=48),
    "mono": tiny_config(channels=3),
    "stereo": tiny_config(channels=6),
    "conv3d-kernel4": tiny_config(extractor="conv3d", kernel=4, time_kernel=2),
    "transformer-kernel4": tiny_config(differentiator="transformer", time_kernel=4),
}
MEMORIES = [
    "diff",
    "absDiff",
    "sqDiff",
    "absdiff+sqdiff",
    "L1",
    "L2",
    "cosSim",
    "l1+l2",
    "l1+cossim",
    "l2+cossim",
    "l1+l2+cossim",
    "l1cross",
    "l2cross",
    "cossimcross",
    "l1cross+l2cross",
    "l1cross+cossimcross",
    "l2cross+cossimcross",
    "l1cross+l2cross+cossimcross",
    "sqdiff+l1cross+l2cross",
    "diffcross",
]
for memory in MEMORIES:
    VARIANTS[f"memory-{memory}"] = tiny_config(memory=memory)
for differentiator in ("lstm", "rnn", "dense", "transformer"):
    VARIANTS[f"differentiator-{differentiator}"] = tiny_config(differentiator=differentiator)


@pytest.mark.parametrize("name", sorted(VARIANTS))
def test_every_variant_embeds_scores_and_trains(name: str) -> None:
    config = VARIANTS[name]
    if config.head == "classifier":
        config = dataclasses.replace(config, classes=3)
    model = build_model(config, seed=0)
    frames, ref, test = _windows(config)
    embeddings = model.embed(frames)
    assert embeddings.shape == (frames.shape[0], config.frame_features)
    logits = model.forward_batch(frames, ref, test)
    assert logits.shape == (3,)
    assert torch.isfinite(logits).all()
    scored = model.score_embeddings(embeddings[ref], embeddings[test])
    assert scored.shape == (3,)
    probabilities = model.probabilities(embeddings[ref], embeddings[test])
    assert ((probabilities >= 0) & (probabilities <= 1)).all()
    # a gradient reaches the extractor (when there is one with weights) through the pair loss
    loss = (
        torch.nn.functional.cross_entropy(model.classify(frames), torch.zeros(len(frames)).long())
        if config.head == "classifier"
        else torch.nn.functional.binary_cross_entropy_with_logits(logits, torch.ones(3))
    )
    loss.backward()  # type: ignore[no-untyped-call]
    trained = [p for p in model.parameters() if p.grad is not None and p.grad.abs().sum() > 0]
    assert trained, name


@pytest.mark.parametrize("name", sorted(VARIANTS))
def test_dedup_forward_equals_the_naive_forward(name: str) -> None:
    config = VARIANTS[name]
    if config.head == "classifier":
        config = dataclasses.replace(config, classes=3)
    model = build_model(config, seed=1).eval()
    frames, ref, test = _windows(config)
    with torch.no_grad():
        dedup = model.forward_batch(frames, ref, test)
        naive = model(frames[ref], frames[test])
    torch.testing.assert_close(dedup, naive, rtol=1e-5, atol=1e-5)


def test_dedup_runs_the_extractor_once_per_distinct_frame() -> None:
    config = tiny_config()
    model = build_model(config, seed=0)
    seen: list[int] = []
    model.extractor.register_forward_hook(lambda _m, args, _o: seen.append(args[0].shape[0]))
    frames, ref, test = _windows(config, batch=4)
    model.forward_batch(frames, ref, test)
    assert seen == [frames.shape[0]]  # 16 distinct frames, not 2 * 4 * 10 = 80
    seen.clear()
    model(frames[ref], frames[test])
    assert sum(seen) == 80


def test_the_extractor_is_siamese() -> None:
    """One set of weights embeds both branches, and the gradients of both meet in it."""
    config = tiny_config()
    model = build_model(config, seed=0)
    convs = [m for m in model.modules() if isinstance(m, torch.nn.Conv2d)]
    assert len(convs) == config.layers  # one extractor, not two
    calls: list[torch.nn.Module] = []
    model.extractor.register_forward_hook(lambda m, _a, _o: calls.append(m))
    frames, ref, test = _windows(config, batch=2)
    model(frames[ref], frames[test])
    assert len(calls) == 2
    assert calls[0] is calls[1]
    weight = convs[0].weight
    for branch in ("ref", "test"):
        model.zero_grad()
        e = model.embed(frames)
        r, t = e[ref], e[test]
        r, t = (r, t.detach()) if branch == "ref" else (r.detach(), t)
        model.score_embeddings(r, t).sum().backward()  # type: ignore[no-untyped-call]
        assert weight.grad is not None
        assert weight.grad.abs().sum() > 0, branch
    model.eval()
    with torch.no_grad():
        e = model.embed(frames)
        memory = memory_layer(e[ref], e[ref], parse_memory("l1cross"))
    assert torch.allclose(torch.diagonal(memory, dim1=1, dim2=2), torch.zeros(2, 10), atol=1e-6)


def test_frame_norm_cancels_a_frames_exposure() -> None:
    """input_norm="frame": a frame and the same frame darker (gain and offset) embed alike."""
    config = tiny_config(input_norm="frame")
    model = build_model(config, seed=0).eval()
    frames = _frames(4, config).float()
    darker = (frames * 0.6 + 12.0).round()
    with torch.no_grad():
        bright, dim = model.embed(frames.to(torch.uint8)), model.embed(darker.to(torch.uint8))
        plain = build_model(tiny_config(), seed=0).eval()
        plain_gap = plain.embed(frames.to(torch.uint8)) - plain.embed(darker.to(torch.uint8))
    gap = (bright - dim).abs().max().item()
    assert gap < 0.05 * bright.abs().max().item()
    assert plain_gap.abs().max().item() > 10 * gap  # without it, exposure moves the embedding


def test_local_norm_cancels_light_that_falls_off_across_the_frame() -> None:
    """input_norm="local": a frame lit by a left-to-right ramp embeds like the frame itself,
    where "frame" (one gain for the whole frame) cannot undo the ramp."""
    config = tiny_config(input_norm="local")
    frames = _frames(4, config).float()
    ramp = torch.linspace(0.45, 1.0, config.width)[None, None, None, :]
    lit = (frames * ramp).round().to(torch.uint8)
    gaps = {}
    with torch.no_grad():
        for norm in ("local", "frame"):
            model = build_model(tiny_config(input_norm=norm), seed=0).eval()
            a, b = model.embed(frames.to(torch.uint8)), model.embed(lit)
            gaps[norm] = ((a - b).norm(dim=1) / a.norm(dim=1)).max().item()
    assert gaps["local"] < 0.25
    assert gaps["frame"] > 1.5 * gaps["local"]


def test_local_contrast_is_zero_mean_unit_spread_where_there_is_texture() -> None:
    from drivelog.model.extractor import local_contrast

    generator = torch.Generator().manual_seed(0)
    texture = torch.rand(1, 3, 47, 84, generator=generator)
    out = local_contrast(texture * 0.5 + 0.2)  # gain and offset: nearly the same result
    same = local_contrast(texture)
    assert ((out - same).norm() / same.norm()).item() < 0.1
    inner = out[..., 10:-10, 10:-10]
    assert abs(inner.mean().item()) < 0.05
    assert 0.8 < inner.std().item() < 1.2


def test_unit_embeddings_have_length_one() -> None:
    config = tiny_config(unit_embedding=True)
    model = build_model(config, seed=0).eval()
    with torch.no_grad():
        lengths = model.embed(_frames(5, config)).norm(dim=1)
    assert torch.allclose(lengths, torch.ones(5), atol=1e-5)
    assert config.name.endswith(",unit_embedding=True)")


def test_the_naive_classifier_classifies_and_scores_by_cosine() -> None:
    config = tiny_config(**PRESETS["naive"], classes=5)
    model = build_model(config, seed=0).eval()
    frames = _frames(12, config)
    with torch.no_grad():
        assert model.classify(frames).shape == (12, 5)
        e = model.embed(frames)
        same = model.probabilities(e[None, :10], e[None, :10])
    # identical windows: cosine 1 -> probability 1; the threshold maps to 0.5
    torch.testing.assert_close(same, torch.ones(1))
    assert {p.shape for p in model.scoring_parameters()} != {p.shape for p in model.parameters()}
    with pytest.raises(TrainError, match="no classifier head"):
        build_model(tiny_config()).classify(frames)


def test_threshold_maps_cosine_piecewise_linearly() -> None:
    config = tiny_config(**PRESETS["remDIF"], cosine_threshold=0.2)
    model = build_model(config, seed=0)
    head = model.differentiator
    cosines = torch.tensor([-1.0, 0.2, 1.0, 0.6]).reshape(4, 1, 1)
    p = head.probability(cosines)  # type: ignore[operator]
    torch.testing.assert_close(p, torch.tensor([0.0, 0.5, 1.0, 0.75]))


def test_channels_last_gives_the_same_scores() -> None:
    config = tiny_config()
    model = build_model(config, seed=0).eval()
    frames, ref, test = _windows(config)
    with torch.no_grad():
        plain = model.forward_batch(frames, ref, test)
        model.use_channels_last()
        fast = model.forward_batch(frames, ref, test)
    torch.testing.assert_close(plain, fast, rtol=1e-4, atol=1e-4)


def test_bf16_autocast_runs_only_the_extractor_in_bf16() -> None:
    config = tiny_config()
    model = build_model(config, seed=0)
    frames, ref, test = _windows(config)
    with torch.autocast("cpu", dtype=torch.bfloat16):
        embeddings = model.embed(frames)
        logits = model.forward_batch(frames, ref, test)
    assert embeddings.dtype == torch.bfloat16
    assert logits.dtype == torch.float32


def test_build_model_is_reproducible_for_a_seed() -> None:
    a, b, c = (build_model(tiny_config(), seed=s) for s in (3, 3, 4))
    for (name, x), (_, y), (_, z) in zip(
        a.state_dict().items(), b.state_dict().items(), c.state_dict().items(), strict=True
    ):
        assert torch.equal(x, y), name
        if x.ndim >= 2:  # conv and dense weights are random; batch norm starts at 1 and 0
            assert not torch.equal(x, z), name


# --- the memory layer ------------------------------------------------------------------------


def test_distances_match_their_definitions() -> None:
    rng = np.random.default_rng(0)
    ref = torch.from_numpy(rng.normal(size=(2, 4, 5)))
    test = torch.from_numpy(rng.normal(size=(2, 4, 5)))
    l1 = distance(ref, test, "l1", cross=True)
    l2 = distance(ref, test, "l2", cross=True)
    cos = distance(ref, test, "cossim", cross=True)
    assert l1.shape == l2.shape == cos.shape == (2, 4, 4)
    for b in range(2):
        for t in range(4):
            for s in range(4):
                d = (test[b, t] - ref[b, s]).numpy()
                assert l1[b, t, s] == pytest.approx(np.abs(d).sum())
                assert l2[b, t, s] == pytest.approx(np.sqrt((d**2).sum()), abs=1e-6)
                cosine = test[b, t] @ ref[b, s] / (test[b, t].norm() * ref[b, s].norm())
                assert cos[b, t, s] == pytest.approx(float(cosine))
    paired = distance(ref, test, "sqdiff", cross=False)
    torch.testing.assert_close(paired, (test - ref) ** 2)
    cross_vector = distance(ref, test, "diff", cross=True)
    assert cross_vector.shape == (2, 4, 4 * 5)
    torch.testing.assert_close(cross_vector[1, 2, 3 * 5 : 4 * 5], test[1, 2] - ref[1, 3])
    both = memory_layer(ref, test, parse_memory("l1cross+l2cross"))
    torch.testing.assert_close(both, torch.cat([l1, l2], dim=-1))
    torch.testing.assert_close(memory_layer(ref, test, ()), torch.cat([ref, test], dim=-1))


def test_l2_has_a_finite_gradient_for_identical_embeddings() -> None:
    x = torch.ones(1, 3, 4, requires_grad=True)
    distance(x, x.detach(), "l2", cross=True).sum().backward()  # type: ignore[no-untyped-call]
    assert torch.isfinite(x.grad).all()  # type: ignore[arg-type]


@pytest.mark.parametrize(
    ("memory", "features"),
    [
        ("l1cross+l2cross", 20),
        ("diff", 50),
        ("absdiff+sqdiff", 100),
        ("l1+l2+cossim", 3),
        ("cossimcross", 10),
        ("sqdiff+l1cross+l2cross", 70),
        ("diffcross", 500),
        ("none", 100),
    ],
)
def test_memory_feature_widths(memory: str, features: int) -> None:
    assert MCNConfig(memory=memory).memory_features == features


def test_parse_memory_reads_the_papers_names() -> None:
    assert parse_memory("L1 cross+L2 cross") == (("l1", True), ("l2", True))
    assert parse_memory("absDiff+cosSim") == (("absdiff", False), ("cossim", False))
    assert parse_memory("none") == ()
    with pytest.raises(TrainError, match="unknown distance 'l3'"):
        parse_memory("l1+l3")
    with pytest.raises(TrainError, match="listed twice"):
        parse_memory("l1cross+L1cross")


# --- configs ---------------------------------------------------------------------------------


def test_conv3d_pools_time_after_the_first_block() -> None:
    assert [conv3d_time_steps(10, n) for n in (1, 2, 3, 4)] == [10, 5, 3, 2]
    config = model_preset("conv3d")
    assert config.steps == 2
    assert config.frame_features == 6 * 47 * 84
    assert config.memory_features == 4  # 2x2 L1 and L2 matrices


def test_presets_and_names() -> None:
    assert model_preset("lstm") == MCNConfig()
    assert MCNConfig().name == "mcn-lstm"
    assert model_preset("REMMEM").name == "remMEM"
    assert model_preset("naive").name == "naive-classifier"
    assert MCNConfig(layers=5, kernel=4).name == "mcn-lstm(layers=5,kernel=4)"
    with pytest.raises(TrainError, match="unknown model 'gru'"):
        model_preset("gru")


@pytest.mark.parametrize(
    ("overrides", "message"),
    [
        ({"layers": 0}, "layers must be >= 1"),
        ({"window": 1}, "window must be >= 2"),
        ({"extractor": "vgg"}, "extractor must be one of"),
        ({"differentiator": "gru"}, "differentiator must be one of"),
        ({"transformer_heads": 3}, "must divide transformer_dim"),
        ({"differentiator": "threshold"}, "set memory='cossim'"),
        ({"head": "classifier"}, "use model_preset"),
        ({"memory": "l5"}, "unknown distance"),
        ({"input_norm": "batch"}, "input_norm must be one of"),
        ({"extractor": "none", "input_norm": "frame"}, "belong to the Conv extractor"),
    ],
)
def test_bad_model_configs_name_the_field(overrides: dict[str, object], message: str) -> None:
    with pytest.raises(TrainError, match=message):
        MCNConfig(**overrides)  # type: ignore[arg-type]


def test_configs_round_trip_through_dicts() -> None:
    model = MCNConfig(layers=5, dense_units=(32, 8), memory="l2cross")
    assert MCNConfig.from_dict(model.to_dict()) == model
    train = TrainConfig(model=model, epochs=3, max_minutes=2.5, precision="fp32")
    assert TrainConfig.from_dict(train.to_dict()) == train
    with pytest.raises(TrainError, match=r"unknown key\(s\) dropout; valid keys are extractor,"):
        MCNConfig.from_dict({**model.to_dict(), "dropout": 0.5})


@pytest.mark.parametrize(
    ("overrides", "message"),
    [
        ({"epochs": 0}, "epochs must be >= 1"),
        ({"max_steps": 0}, "max_steps must be >= 1"),
        ({"max_minutes": 0.0}, "max_minutes must be > 0"),
        ({"sections_per_step": 0}, "sections_per_step"),
        ({"learning_rate": 0.0}, "learning_rate"),
        ({"precision": "fp16"}, "precision must be one of"),
        ({"device": "tpu"}, "device must be one of"),
        ({"threads": 0}, "threads must be >= 1"),
    ],
)
def test_bad_train_configs_name_the_field(overrides: dict[str, object], message: str) -> None:
    with pytest.raises(TrainError, match=message):
        TrainConfig(**overrides)  # type: ignore[arg-type]


def test_synthetic_batches_are_valid_pair_batches() -> None:
    batch = SyntheticPairs().batches(seed=0)[0]
    assert batch.frames.dtype == np.uint8
    assert batch.ref_index.shape == batch.test_index.shape == (8, 10)
    assert batch.ref_index.max() < batch.frames.shape[0]
    assert isinstance(build_model(tiny_config()), MCN)
