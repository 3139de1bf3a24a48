"""Network, loss, crops/augmentation and training on a toy row (tiny model, few steps)."""

from dataclasses import asdict

import numpy as np
import pytest
import torch

from fruitpipe.errors import FruitpipeError
from fruitpipe.io.points import PointTable
from fruitpipe.segment.data import (
    SegmenterAugmentation,
    augment,
    crop_indices,
    instance_centres,
    sample_batch,
    scene_from_points,
    thinned,
)
from fruitpipe.segment.infer import segment_row
from fruitpipe.segment.loss import LossWeights, lovasz_softmax, segmentation_loss
from fruitpipe.segment.model import ModelConfig, PanopticNet
from fruitpipe.segment.settings import SegmentConfig, segment_config, settings_infer
from fruitpipe.segment.train import (
    inherited_bandwidth,
    load_checkpoint,
    load_segmenter,
    reselect_bandwidth,
    train_segmenter,
)


def toy_row(seed=0, length=0.6, n_fruit=8):
    """Ground (brown), leaves (green discs) and fruit (red spheres) along x: ~15 k points."""
    rng = np.random.default_rng(seed)
    area = lambda a: int(a / 4e-6)  # one point per 2 mm x 2 mm  # noqa: E731
    parts = [
        (
            np.column_stack(
                [
                    rng.uniform(0, length, area(length * 0.2)),
                    rng.uniform(-0.1, 0.1, area(length * 0.2)),
                    np.zeros(area(length * 0.2)),
                ]
            ),
            (120, 90, 60),
            0,
        )
    ]
    for k in range(6):
        r = np.sqrt(rng.uniform(0, 1, 400)) * 0.03
        a = rng.uniform(0, 2 * np.pi, 400)
        leaf = np.column_stack(
            [length * (k + 0.5) / 6 + r * np.cos(a), r * np.sin(a), 0.2 + 0.3 * r * np.sin(a)]
        )
        parts.append((leaf, (60, 140, 50), 0))
    for k in range(n_fruit):
        radius = rng.uniform(0.008, 0.015)
        v = rng.normal(size=(area(4 * np.pi * radius**2), 3))
        centre = np.array([length * (k + 0.5) / n_fruit, rng.uniform(-0.04, 0.04), 0.1])
        parts.append((centre + radius * v / np.linalg.norm(v, axis=1, keepdims=True), (200, 40, 40), k + 1))
    xyz = np.concatenate([p[0] for p in parts])
    rgb = np.concatenate([np.tile(p[1], (len(p[0]), 1)) for p in parts])
    rgb = np.clip(rgb + rng.normal(0, 8, rgb.shape), 0, 255).astype(np.uint8)
    inst = np.concatenate([np.full(len(p[0]), p[2], np.uint32) for p in parts])
    return PointTable(xyz=xyz + rng.normal(0, 3e-4, xyz.shape), rgb=rgb, instance=inst)


@pytest.fixture(autouse=True, scope="module")
def one_thread():
    """Tiny tensors: one thread is faster than two, and much faster on a shared machine."""
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)


TINY = {
    "model": {
        "voxel_size": 0.006,
        "channels": [8, 8, 8, 16, 16, 16, 8, 8, 8],
        "offset_channels": [8, 8],
        "offset_hidden": 8,
    },
    "train": {
        "epochs": 4,
        "steps_per_epoch": 5,
        "batch_size": 1,
        "lr": 0.01,
        "crop_width": 0.3,
        "val_every": 2,
        "ema_decay": 0.0,
    },
    "infer": {
        "tile_width": 0.3,
        "tile_overlap": 0.1,
        "bandwidth_unit": "m",
        "bandwidth": 0.015,
        "bandwidth_grid": [0.01, 0.02],
    },
}


def test_lovasz_softmax_is_zero_when_perfect_and_matches_hand_case():
    labels = torch.tensor([0, 1, 1, 0])
    perfect = torch.nn.functional.one_hot(labels, 2).float()
    assert float(lovasz_softmax(perfect, labels)) == pytest.approx(0.0)
    # Binary class 1 with probabilities [0.5, 0.5, 1, 0]: errors sorted [0.5 (fg), 0.5 (bg), 0, 0]
    # Jaccard steps: 1 - 1/2 = 0.5, then 1 - 1/3 - 0.5 = 1/6; class 1 loss = 0.5*0.5 + 0.5/6.
    probs = torch.tensor([[0.5, 0.5], [0.5, 0.5], [0.0, 1.0], [1.0, 0.0]])
    labels = torch.tensor([1, 0, 1, 0])
    expected = (0.25 + 0.5 / 6 + 0.25 + 0.5 / 6) / 2  # class 0 is symmetric
    assert float(lovasz_softmax(probs, labels)) == pytest.approx(expected)


def test_cross_entropy_supervises_background_points():
    logits = torch.zeros(4, 2, requires_grad=True)
    semantic = torch.tensor([0, 0, 0, 1])
    terms = segmentation_loss(logits, torch.zeros(4, 3), semantic, torch.zeros(4, 3), LossWeights(1, 0, 0))
    terms["loss"].backward()
    assert torch.all(logits.grad[:3].abs().sum(dim=1) > 0)


def test_offset_loss_only_on_fruit_points():
    offsets = torch.tensor([[9.0, 9, 9], [1.0, 0, 0]])
    terms = segmentation_loss(
        torch.zeros(2, 2), offsets, torch.tensor([0, 1]), torch.zeros(2, 3), LossWeights(0, 0, 1)
    )
    assert float(terms["offset"]) == pytest.approx(1.0)


def test_augmented_offsets_point_at_the_augmented_fruit_centre():
    table = toy_row()
    scene = scene_from_points(table)
    rng = np.random.default_rng(1)
    idx = crop_indices(scene, 0.3, rng)
    assert (scene.instance[idx] > 0).any()
    xyz, centre = augment(scene.xyz[idx], scene.centre[idx], SegmenterAugmentation(jitter_sigma=0.0), rng)
    inst = scene.instance[idx]
    whole = [i for i in np.unique(inst[inst > 0]) if (inst == i).sum() == (scene.instance == i).sum()]
    assert whole
    for i in whole:
        assert np.allclose(centre[inst == i], xyz[inst == i].mean(axis=0), atol=1e-9)
    assert np.allclose(
        instance_centres(np.array([[0.0, 0, 0], [2, 0, 0], [5, 5, 5]]), np.array([3, 3, 0])),
        [[1, 0, 0], [1, 0, 0], [0, 0, 0]],
    )


def test_paper_augmentation_keeps_every_point_and_its_colour():
    scene = scene_from_points(toy_row())
    paper = SegmenterAugmentation(keep=(1.0, 1.0), light_gain=0.0, light_tint=0.0)
    b = sample_batch([scene], 1, 10.0, paper, np.random.default_rng(0))
    assert len(b.xyz) == len(scene.xyz)
    assert np.array_equal(np.sort(b.rgb, axis=0), np.sort(scene.rgb, axis=0))


def test_density_and_light_augmentation_thin_the_crop_and_relight_it():
    scene = scene_from_points(toy_row())
    idx = np.arange(10_000)
    kept = thinned(idx, (0.5, 0.5), np.random.default_rng(0))
    assert np.all(np.diff(kept) > 0) and abs(len(kept) - 5_000) < 200
    assert thinned(idx, (1.0, 1.0), np.random.default_rng(0)) is idx
    aug = SegmenterAugmentation(keep=(0.3, 0.6), light_gain=0.25, light_tint=0.08)
    b = sample_batch([scene], 1, 10.0, aug, np.random.default_rng(3))
    assert 0.25 * len(scene.xyz) < len(b.xyz) < 0.65 * len(scene.xyz)
    assert np.all((b.rgb >= 0) & (b.rgb <= 1))
    ratio = b.rgb.mean(axis=0) / scene.rgb.mean(axis=0)  # one factor per channel, up to sampling
    assert np.all(np.abs(ratio - 1) > 0.005) and np.all(np.abs(ratio - 1) < 0.6)


def test_network_returns_per_point_outputs():
    torch.manual_seed(0)
    net = PanopticNet(segment_config(TINY).model)
    b = sample_batch(
        [scene_from_points(toy_row())], 2, 0.3, SegmenterAugmentation(), np.random.default_rng(0)
    )
    logits, offsets = net(torch.from_numpy(b.xyz), torch.from_numpy(b.rgb), torch.from_numpy(b.batch))
    assert logits.shape == (len(b.xyz), 2) and offsets.shape == (len(b.xyz), 3)
    with pytest.raises(ValueError):
        ModelConfig(channels=[8] * 5)


def test_training_reduces_the_loss_and_checkpoint_round_trips():
    table = toy_row()
    result = train_segmenter([table], [table], segment_config(TINY))
    losses = [h["loss"] for h in result.history]
    assert losses[-1] < 0.8 * losses[0]
    assert [r["bandwidth"] for r in result.bandwidth_table] == [0.01, 0.02]
    assert result.bandwidth in (0.01, 0.02)
    net, cfg, bandwidth = load_segmenter(result.checkpoint())
    assert isinstance(cfg, SegmentConfig) and bandwidth == result.bandwidth
    pred = segment_row(net, table.xyz, table.rgb, cfg.infer, bandwidth)
    assert pred.instance.shape == (len(table),) and pred.instance.dtype == np.uint32
    assert pred.confidence.dtype == np.float32 and np.all((pred.confidence >= 0) & (pred.confidence <= 1))


def test_a_checkpoint_from_before_the_bandwidth_unit_clusters_in_metres():
    result = train_segmenter([toy_row()], [], segment_config(TINY))
    checkpoint = result.checkpoint()
    assert checkpoint["config"]["infer"].pop("bandwidth_unit") == "m"
    assert load_segmenter(checkpoint)[1].infer.bandwidth_unit == "m"
    in_spreads = {"bandwidth_unit": "centre_spread", "bandwidth": 2.5, "bandwidth_grid": [2, 3]}
    spread = segment_config({**TINY, "infer": {**TINY["infer"], **in_spreads}})
    assert load_segmenter(train_segmenter([toy_row()], [], spread).checkpoint())[1].infer.bandwidth_unit == (
        "centre_spread"
    )


def test_a_checkpoint_from_before_test_time_turns_runs_the_network_once():
    # Its bandwidth was chosen on one view per tile; a checkpoint stores the turns it chose under.
    checkpoint = train_segmenter(
        [toy_row()], [], segment_config({**TINY, "infer": {**TINY["infer"], "turns": 2}})
    ).checkpoint()
    assert load_segmenter(checkpoint)[1].infer.turns == 2
    one_view, _ = reselect_bandwidth(
        checkpoint, [toy_row()], {**asdict(segment_config(TINY).infer), "turns": 1}
    )
    assert load_segmenter(one_view)[1].infer.turns == 1  # `segment bandwidth` chooses the views anew
    assert checkpoint["config"]["infer"].pop("turns") == 2
    assert load_segmenter(checkpoint)[1].infer.turns == 1


def test_inference_takes_tiles_and_grid_shifts_from_the_settings_and_the_rest_from_the_checkpoint():
    trained = segment_config({**TINY, "infer": {**TINY["infer"], "turns": 2}})
    checkpoint = train_segmenter([toy_row()], [], trained).checkpoint()
    assert checkpoint["config"]["infer"].pop("shifts") == 2  # the preset's; now one from before shifts
    _, cfg, _ = load_segmenter(checkpoint)
    assert cfg.infer.shifts == 1
    preset = {"infer": {**asdict(cfg.infer), "shifts": 3, "tile_width": 0.4, "turns": 4, "bandwidth": 0.03}}
    infer = settings_infer(cfg.infer, preset)
    assert (infer.shifts, infer.tile_width) == (3, 0.4)
    assert (infer.turns, infer.bandwidth, infer.bandwidth_unit) == (2, cfg.infer.bandwidth, "m")


def test_the_kept_weights_are_the_moving_average_of_every_step(monkeypatch):
    # Oracle: the parameters after each optimiser step, recorded, averaged by hand.
    import fruitpipe.segment.train as train_module

    steps = []

    class Recording(torch.optim.AdamW):
        def step(self, closure=None):
            out = super().step(closure)
            steps.append([p.detach().clone() for group in self.param_groups for p in group["params"]])
            return out

    monkeypatch.setattr(train_module.torch.optim, "AdamW", Recording)
    decay = 0.6
    cfg = segment_config(
        {**TINY, "train": {**TINY["train"], "epochs": 2, "steps_per_epoch": 2, "ema_decay": decay}}
    )
    start = PanopticNet(cfg.model)
    names = [name for name, _ in start.named_parameters()]
    init = {name: value.clone() for name, value in start.state_dict().items()}
    initial = [init[name] for name in names]
    result = train_segmenter([toy_row()], [], cfg, init=init)
    assert len(steps) == 4
    average = initial
    for weights in steps:
        average = [decay * a + (1 - decay) * w for a, w in zip(average, weights)]
    for name, expected in zip(names, average):
        torch.testing.assert_close(result.state_dict[name], expected)
    assert not torch.equal(result.state_dict[names[0]], steps[-1][0])  # not the last step's weights


def test_load_checkpoint_names_a_missing_or_foreign_file(tmp_path):
    foreign = tmp_path / "weights.pt"
    torch.save({"weights": torch.zeros(2)}, foreign)
    with pytest.raises(FruitpipeError, match=r"weights\.pt.*not a segmenter checkpoint.*format None"):
        load_checkpoint(str(foreign))
    with pytest.raises(FruitpipeError, match="no such file"):
        load_checkpoint(str(tmp_path / "missing.pt"))


def test_fine_tuning_scores_and_keeps_the_shipped_bandwidth():
    # Fine-tuning scores every checkpoint at the shipped model's bandwidth and keeps it; the
    # grid's table is still written. Oracle: the evaluator on segment_row at each bandwidth.
    from fruitpipe.metrics.panoptic import PanopticEvaluator

    table = toy_row()
    start = train_segmenter(
        [table], [table], segment_config({**TINY, "train": {**TINY["train"], "epochs": 12}})
    )
    # A preset bandwidth that merges neighbouring fruit: scored there, the start would lose.
    infer = {**TINY.get("infer", {}), "bandwidth": 0.08}
    cfg = segment_config({**TINY, "train": {**TINY["train"], "epochs": 1}, "infer": infer})
    net, _, _ = load_segmenter(start.checkpoint())
    per_bandwidth = {}
    for bandwidth in (start.bandwidth, cfg.infer.bandwidth):
        evaluator = PanopticEvaluator(min_points=20)
        evaluator.add(table.instance, segment_row(net, table.xyz, table.rgb, cfg.infer, bandwidth).instance)
        per_bandwidth[bandwidth] = 100 * evaluator.scores()["fruit"].pq
    assert per_bandwidth[cfg.infer.bandwidth] < per_bandwidth[start.bandwidth] - 5
    tuned = train_segmenter([table], [table], cfg, init=start.state_dict, init_bandwidth=start.bandwidth)
    assert tuned.history[0]["epoch"] == 0
    assert tuned.history[0]["val_fruit_PQ"] == pytest.approx(per_bandwidth[start.bandwidth])
    assert tuned.bandwidth == start.bandwidth
    assert [row["bandwidth"] for row in tuned.bandwidth_table] == list(cfg.infer.bandwidth_grid)
    # Without a bandwidth of its own (another unit), the start is scored at the preset's.
    plain = train_segmenter([table], [table], cfg, init=start.state_dict)
    assert plain.history[0]["val_fruit_PQ"] == pytest.approx(per_bandwidth[cfg.infer.bandwidth])


@pytest.mark.parametrize(
    ("unit", "turns", "inherited"), [("m", 2, True), ("m", 1, False), ("centre_extent", 2, False)]
)
def test_fine_tuning_inherits_a_bandwidth_only_chosen_in_the_same_unit_and_views(unit, turns, inherited):
    # A bandwidth chosen on two views does not carry to one view, nor one in metres to extents.
    start = segment_config({**TINY, "infer": {**TINY["infer"], "turns": 2}})
    grid = {"bandwidth": 1.5, "bandwidth_grid": [1.0, 1.5]} if unit == "centre_extent" else {}
    now = segment_config({**TINY, "infer": {**TINY["infer"], "bandwidth_unit": unit, "turns": turns, **grid}})
    assert inherited_bandwidth("shipped.pt", start, 0.02, now) == (0.02 if inherited else None)


@pytest.mark.parametrize("position", ["voxel", "tile"])
def test_a_voxel_positioned_network_answers_the_same_wherever_the_row_stands(position):
    # Moved by whole voxels of the coarsest stage (16 of the finest: four stride-2 stages), a tile
    # holds the same points in the same voxels at every stage: with `voxel` the network sees
    # the same input, with `tile` (the reference) its xyz features change.
    model = {**TINY["model"], "voxel_size": 0.25, "position": position}
    net = PanopticNet(segment_config({**TINY, "model": model}).model).eval()
    rng = np.random.default_rng(0)
    xyz = torch.from_numpy(rng.integers(-512, 512, (300, 3)) / 1024.0).float()  # exact in float32
    rgb = torch.rand(300, 3, generator=torch.Generator().manual_seed(0))
    shift = torch.tensor([4.0, -8.0, 12.0])  # whole coarsest voxels (16 × 0.25 m)
    with torch.no_grad():
        (logits, offsets), (moved_logits, moved_offsets) = net(xyz, rgb), net(xyz + shift, rgb)
    same = torch.allclose(logits, moved_logits, atol=1e-6) and torch.allclose(
        offsets, moved_offsets, atol=1e-6
    )
    assert same == (position == "voxel")


def test_a_checkpoint_from_before_the_position_choice_reads_as_tile_and_is_not_fine_tuned_as_voxel():
    from fruitpipe.segment.train import check_fits

    checkpoint = train_segmenter(
        [toy_row()], [], segment_config({**TINY, "train": {**TINY["train"], "epochs": 1}})
    )
    checkpoint = checkpoint.checkpoint()
    assert checkpoint["config"]["model"].pop("position") == "voxel"  # the schema's default
    _, cfg, _ = load_segmenter(checkpoint)
    assert cfg.model.position == "tile"
    check_fits("old.pt", cfg, {**TINY["model"], "position": "tile"}, "segment.presets.tiny.model", whole=True)
    with pytest.raises(
        FruitpipeError,
        match="old.pt: model position tile, but config segment.presets.tiny.model.position is voxel",
    ):
        check_fits(
            "old.pt", cfg, {**TINY["model"], "position": "voxel"}, "segment.presets.tiny.model", whole=True
        )
