"""Training the learned matcher on a tiny hand-made scene, and its command-line steps."""

from __future__ import annotations

import copy
import itertools
import json

import numpy as np
import pandas as pd
import pyarrow.parquet as pq
import pytest
import torch

from fruitpipe.cli import main
from fruitpipe.io.fruits import fruits_from_points, write_fruits
from fruitpipe.io.matches import read_matches
from fruitpipe.io.parquet import metadata_of
from fruitpipe.io.points import PointTable, write_points
from fruitpipe.matcher import train as matcher_train
from fruitpipe.matcher.data import (
    MotionModel,
    Pair,
    SessionFruits,
    augment_pair,
    sample_window,
    self_pair,
    split_along_row,
)
from fruitpipe.matcher.descriptors import read_descriptors
from fruitpipe.matcher.model import ReidModel
from fruitpipe.matcher.network import SCORES
from fruitpipe.matcher.settings import MatcherAugmentation, MatcherTraining, NetworkConfig, SupportConfig
from fruitpipe.matcher.summary import fruit_summary
from fruitpipe.matcher.support import extract_supports
from fruitpipe.matcher.train import (
    calibrate_no_match,
    clearly_better,
    train_model,
    validation_counts,
    validation_mf1,
)

SUPPORT = SupportConfig(radius=0.04, voxel_size=0.003, max_points=192)
MATCHER = NetworkConfig(
    model_dim=64, ff_dim=64, heads=4, dropout=0.0, spatial_prior=False, summary_prior=False
)


@pytest.fixture(autouse=True, scope="module")
def one_torch_thread():
    """One thread: on a shared machine two spinning threads are many times slower."""
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)


def _sphere(centre, radius, colour, n, rng):
    d = rng.normal(size=(n, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    rgb = np.clip(colour + rng.normal(0, 6, (n, 3)), 0, 255).astype(np.uint8)
    return centre + radius * d, rgb


def tiny_season(seed: int = 0, length: float = 1.2):
    """Two sessions of a row of coloured spheres, 40 per metre: fruit sway, some picked, some new."""
    rng = np.random.default_rng(seed)
    n = int(round(40 * length))
    centres = np.column_stack(
        [
            np.linspace(0, length, n) + rng.normal(0, 0.004, n),
            rng.normal(0, 0.015, n),
            rng.normal(0, 0.015, n),
        ]
    )
    radii = rng.uniform(0.008, 0.016, n)
    colours = rng.uniform(30, 230, (n, 3))
    ids = np.arange(1, n + 1)
    sessions = []
    for week in range(2):
        if week == 1:
            keep = rng.random(n) > 0.15
            new = 6
            centres = np.concatenate(
                [
                    centres[keep] + rng.normal(0, 0.008, (keep.sum(), 3)),
                    np.column_stack([rng.uniform(0, length, new), rng.normal(0, 0.015, (new, 2))]),
                ]
            )
            radii = np.concatenate([radii[keep] * 1.1, rng.uniform(0.008, 0.016, new)])
            colours = np.concatenate(
                [colours[keep] + rng.normal(0, 8, (keep.sum(), 3)), rng.uniform(30, 230, (new, 3))]
            )
            ids = np.concatenate([ids[keep], np.arange(100, 100 + new)])
        xyz, rgb, inst = [], [], []
        for c, r, col, i in zip(centres, radii, colours, ids):
            p, q = _sphere(c, r, col, 120, rng)
            xyz.append(p), rgb.append(q), inst.append(np.full(len(p), i, dtype=np.uint32))
        clutter = np.column_stack([rng.uniform(0, length, 800), rng.normal(0, 0.03, (800, 2))])
        xyz.append(clutter), rgb.append(np.full((800, 3), (40, 120, 40), np.uint8))
        inst.append(np.zeros(800, np.uint32))
        sessions.append(PointTable(np.concatenate(xyz), np.concatenate(rgb), None, np.concatenate(inst)))
    return sessions


def _session_fruits(points: PointTable) -> SessionFruits:
    fruits = fruits_from_points(points.xyz, points.rgb, points.instance)
    centres = fruits[["x", "y", "z"]].to_numpy()
    return SessionFruits(
        fruits["fruit_id"].to_numpy(np.int64),
        centres,
        extract_supports(points.xyz, points.rgb, centres, SUPPORT.radius, SUPPORT.max_points, 0),
        fruit_summary(fruits),
    )


@pytest.fixture(scope="module")
def pair() -> Pair:
    previous, current = tiny_season(length=2.4)  # ~20 validation fruit: fewer make mF1 a coin toss
    return Pair(_session_fruits(previous), _session_fruits(current))


def test_spatial_split_cuts_both_sessions_along_the_row(pair):
    train, val = split_along_row(pair, 0.2)
    assert len(train.current) + len(val.current) == len(pair.current)
    assert len(val.current) == pytest.approx(0.2 * len(pair.current), abs=2)
    assert train.current.centres[:, 0].max() < val.current.centres[:, 0].min()
    assert train.previous.centres[:, 0].max() < val.current.centres[:, 0].min() + 0.01
    # The target refers to the previous fruit with the same id.
    target = val.target
    matched = target > 0
    assert np.array_equal(val.previous.fruit_id[target[matched] - 1], val.current.fruit_id[matched])
    assert not np.isin(val.current.fruit_id[~matched], val.previous.fruit_id).any()


def test_window_and_augmentation_keep_ids_and_drop_fruit(pair):
    rng = np.random.default_rng(3)
    window = sample_window(pair, 16, 0.05, rng)
    assert len(window.current) == 16
    lo, hi = window.current.centres[:, 0].min(), window.current.centres[:, 0].max()
    inside = (pair.previous.centres[:, 0] >= lo - 0.05) & (pair.previous.centres[:, 0] <= hi + 0.05)
    assert len(window.previous) == inside.sum()
    aug = augment_pair(pair, MatcherAugmentation(dropout_previous=0.5, dropout_current=0.0), rng)
    assert len(aug.current) == len(pair.current) and len(aug.previous) < len(pair.previous)
    assert np.isin(aug.previous.fruit_id, pair.previous.fruit_id).all()
    # Rotation about the centre keeps every point's distance to it (up to the jitter).
    before = np.linalg.norm(pair.current.supports[0].offsets, axis=1)
    after = np.linalg.norm(aug.current.supports[0].offsets, axis=1)
    assert np.abs(before - after).max() < 0.01
    assert not np.allclose(pair.current.supports[0].offsets, aug.current.supports[0].offsets)


def test_self_pair_moves_grows_and_splits_points_as_observed(pair):
    motion = MotionModel.observed([pair], 0.05)
    assert motion is not None and (np.linalg.norm(motion.moves, axis=1) <= 0.05).all()
    # tiny_season moves fruit by N(0, 8 mm) per axis and grows them by 10 %.
    assert np.sqrt(np.mean(motion.moves**2)) == pytest.approx(0.008, rel=0.3)
    target = pair.target
    spread = lambda sup: np.median(np.linalg.norm(sup.offsets, axis=1))  # noqa: E731
    expected = [
        spread(pair.current.supports[i]) / spread(pair.previous.supports[target[i] - 1])
        for i in np.flatnonzero(target > 0)
        if np.linalg.norm(pair.current.centres[i] - pair.previous.centres[target[i] - 1]) <= 0.05
    ]
    assert np.allclose(np.sort(motion.growth), np.sort(expected))
    fruits = pair.previous
    # The observed summary changes: tiny_season's fruit are 10 % larger, same point count.
    assert motion.summary_ratio.shape == (len(motion.moves), 5)
    assert np.median(motion.summary_ratio[:, 0]) == pytest.approx(1.1, rel=0.03)
    assert np.all(motion.summary_ratio[:, 1] == 1.0)
    # Redrawn whole: 25 % larger, half the points, redder.
    ratio = np.array([1.25, 0.5, 1.2, 0.9, 1.0])
    fixed = MotionModel(
        motion.moves, np.full(len(motion.moves), 1.25), np.tile(ratio, (len(motion.moves), 1))
    )
    made = self_pair(fruits, fixed, np.random.default_rng(5))
    assert np.array_equal(made.previous.summary, fruits.summary)
    assert np.allclose(made.current.summary, np.clip(fruits.summary * ratio, 0, 255))
    assert np.array_equal(made.previous.fruit_id, fruits.fruit_id)
    assert np.array_equal(made.current.fruit_id, fruits.fruit_id)
    assert np.array_equal(made.target, np.arange(1, len(fruits) + 1))
    moves = made.current.centres - fruits.centres
    assert all(np.isclose(motion.moves, m).all(axis=1).any() for m in moves)
    key = lambda offsets: {tuple(r) for r in np.round(offsets, 5)}  # noqa: E731
    for k in range(len(fruits)):
        source, before, now = fruits.supports[k], made.previous.supports[k], made.current.supports[k]
        assert len(before.offsets) + len(now.offsets) == len(source.offsets)
        # Disjoint halves of the source points; the current half grown by the drawn ratio.
        assert key(before.offsets) | key(now.offsets / 1.25) == key(source.offsets)
        assert not key(before.offsets) & key(now.offsets / 1.25)


def test_short_training_improves_validation_mf1(pair):
    cfg = MatcherTraining(steps=40, eval_every=10, window_fruit=24, seed=0, lr=1e-3)
    model, info = train_model([pair], SUPPORT, MATCHER, cfg)
    assert info["best_val_mF1"] >= info["initial_val_mF1"] + 0.1
    assert info["best_step"] > 0
    assert sum(info["val_counts"].values()) == info["val_fruit"]
    assert float(model.matcher.no_match_bias) == info["no_match_bias"]
    assert info["calibrated_val_mF1"] == pytest.approx(validation_mf1(model, [split_along_row(pair, 0.2)[1]]))


def test_a_pair_with_no_current_fruit_is_left_out_of_training(pair):
    """A segmenter that found no fruit in a session gives a pair with nothing to match: training
    goes on as if it were not there."""
    cfg = MatcherTraining(steps=10, eval_every=5, window_fruit=24, seed=0, lr=1e-3)
    empty = Pair(pair.previous, pair.current.take(np.zeros(0, np.int64)))
    alone, info_alone = train_model([pair], SUPPORT, MATCHER, cfg)
    beside, info_beside = train_model([empty, pair], SUPPORT, MATCHER, cfg)
    assert info_beside["history"] == info_alone["history"]
    assert all(torch.equal(v, beside.state_dict()[k]) for k, v in alone.state_dict().items())


def test_on_a_tie_fine_tuning_keeps_the_shipped_weights_and_bias(pair, monkeypatch):
    # Every checkpoint scores the same: from scratch the later weights win the tie; fine-tuning
    # keeps its start (it learned from many pairs, the row's validation strip is small).
    cfg = MatcherTraining(steps=4, eval_every=2, window_fruit=24, seed=0)
    start, _ = train_model([pair], SUPPORT, MATCHER, cfg)
    monkeypatch.setattr(matcher_train, "validation_mf1", lambda model, parts, scores="fused": 0.5)
    _, scratch = train_model([pair], SUPPORT, MATCHER, cfg)
    assert scratch["best_step"] == 4
    _, tuned = train_model([pair], SUPPORT, MATCHER, cfg, init=start)
    assert tuned["best_step"] == 0
    monkeypatch.undo()
    # Equally good biases: the one closest to 0 wins.
    _, val = split_along_row(pair, 0.3)
    grid = np.array([-40.0, -30.0])  # both match every query that has a candidate in reach
    _, sweep = calibrate_no_match(start, [val], grid)
    assert sweep[0]["mF1"] == sweep[1]["mF1"]
    assert calibrate_no_match(start, [val], grid)[0] == -30.0


def test_clearly_better_is_a_sign_test_on_the_fruit_decided_differently():
    right = lambda wins, losses, both: (  # noqa: E731
        np.array([True] * wins + [False] * losses + [True] * both),
        np.array([False] * wins + [True] * losses + [True] * both),
    )
    # wins - losses >= 2 sqrt(wins + losses): 4-0 (4 >= 4) and 10-2 (8 >= 6.93) pass; 3-0
    # (3 < 3.46) and 6-2 (4 < 5.66) do not; fruit both get right count for neither side.
    assert clearly_better(*right(4, 0, 30))
    assert clearly_better(*right(10, 2, 0))
    assert not clearly_better(*right(3, 0, 30))
    assert not clearly_better(*right(6, 2, 30))
    assert not clearly_better(*right(0, 0, 30))
    assert not clearly_better(*right(0, 4, 0))


def test_fine_tuning_keeps_the_shipped_weights_unless_clearly_better(pair, monkeypatch):
    # Validation mF1 rises at every check, but every step decides each strip fruit as the start
    # does: from scratch the last step is kept, fine-tuning keeps the shipped weights.
    cfg = MatcherTraining(steps=4, eval_every=2, window_fruit=24, seed=0)
    start, _ = train_model([pair], SUPPORT, MATCHER, cfg)
    checks = itertools.count(1)
    monkeypatch.setattr(
        matcher_train, "validation_mf1", lambda model, parts, scores="fused": next(checks) / 100
    )
    _, scratch = train_model([pair], SUPPORT, MATCHER, cfg)
    assert scratch["best_step"] == 4
    same = (np.arange(1, 21), np.r_[np.arange(1, 11), np.zeros(10, np.int64)])
    monkeypatch.setattr(matcher_train, "validation_decisions", lambda model, parts, scores="fused": same)
    _, tuned = train_model([pair], SUPPORT, MATCHER, cfg, init=start)
    assert tuned["best_step"] == 0
    assert tuned["best_val_mF1"] == tuned["initial_val_mF1"]


def test_fine_tuning_keeps_the_shipped_no_match_biases(pair):
    # Calibrated on every pretraining pair, the shipped biases outweigh one row's pair: a
    # fine-tuned model carries them unchanged, even where the row's own sweep would move them.
    cfg = MatcherTraining(steps=4, eval_every=2, window_fruit=24, seed=0)
    start, _ = train_model([pair], SUPPORT, MATCHER, cfg)
    for scores, value in zip(SCORES, (7.5, -3.25, 2.0)):
        start.matcher.bias(scores).fill_(value)
    assert calibrate_no_match(copy.deepcopy(start), [pair])[0] != 7.5  # the row's sweep would move it
    tuned, info = train_model([pair], SUPPORT, MATCHER, cfg, init=start)
    assert [float(tuned.matcher.bias(s)) for s in SCORES] == [7.5, -3.25, 2.0]
    assert info["no_match_bias"] == 7.5
    assert info["read_out_no_match_bias"]["network"] == 2.0
    assert info["bias_sweep"] == []


def test_no_match_bias_sweep_agrees_with_full_matching_and_keeps_the_best(pair):
    torch.manual_seed(0)
    model = ReidModel(SUPPORT, MATCHER)
    model.eval()
    _, val = split_along_row(pair, 0.3)
    grid = np.array([-30.0, -1.0, 0.0, 1.0, 30.0])
    bias, sweep = calibrate_no_match(model, [val], grid)
    # Oracle: the whole matching path with the bias set on the model, one value at a time.
    for entry in sweep:
        model.matcher.no_match_bias.fill_(entry["bias"])
        assert validation_mf1(model, [val]) == pytest.approx(entry["mF1"])
    best = max(e["mF1"] for e in sweep)
    assert min((e["bias"] for e in sweep if e["mF1"] == best), key=abs) == bias
    # A huge bias answers "no match" everywhere; a huge negative one matches every query
    # that has a candidate within reach.
    model.matcher.no_match_bias.fill_(30.0)
    counts = validation_counts(model, [val])
    assert counts["CM"] + counts["MM"] + counts["FM"] == 0
    model.matcher.no_match_bias.fill_(-30.0)
    counts = validation_counts(model, [val])
    assert counts["TN"] + counts["FN"] < len(val.current) // 2


def test_cli_train_describe_match(tmp_path):
    previous, current = tiny_season(seed=1)
    paths = {}
    for name, points in (("prev", previous), ("cur", current)):
        write_points(tmp_path / f"{name}.points.parquet", points)
        write_fruits(
            tmp_path / f"{name}.fruits.parquet", fruits_from_points(points.xyz, points.rgb, points.instance)
        )
        paths[name] = (str(tmp_path / f"{name}.points.parquet"), str(tmp_path / f"{name}.fruits.parquet"))
    model = str(tmp_path / "matcher.pt")
    small = [
        "--settings",
        '{"matcher": {"support": {"radius": 0.04, "voxel_size": 0.003, "max_points": 128},'
        ' "network": {"model_dim": 32, "ff_dim": 32, "heads": 4},'
        ' "train": {"steps": 3, "eval_every": 3, "window_fruit": 16}}}',
    ]
    assert (
        main(
            [
                "reid",
                "train",
                "--previous-points",
                paths["prev"][0],
                "--previous-fruits",
                paths["prev"][1],
                "--current-points",
                paths["cur"][0],
                "--current-fruits",
                paths["cur"][1],
                "--out",
                model,
                "--summary",
                str(tmp_path / "summary.json"),
                *small,
            ]
        )
        == 0
    )
    # Fine-tuning starts from the model: its weights are the step-0 model to beat on validation.
    train_args = [
        "reid", "train",
        "--previous-points", paths["prev"][0], "--previous-fruits", paths["prev"][1],
        "--current-points", paths["cur"][0], "--current-fruits", paths["cur"][1],
    ]  # fmt: skip
    tuned = str(tmp_path / "tuned.pt")
    summary = tmp_path / "tuned.json"
    assert main([*train_args, "--init", model, "--out", tuned, "--summary", str(summary), *small]) == 0
    record = json.loads(summary.read_text())
    assert record["best_val_mF1"] >= record["initial_val_mF1"]
    for name in ("prev", "cur"):
        assert (
            main(
                [
                    "reid",
                    "describe",
                    "--points",
                    paths[name][0],
                    "--fruits",
                    paths[name][1],
                    "--model",
                    model,
                    *small,  # the settings the model was trained with: describe checks they fit
                    "--out",
                    str(tmp_path / f"{name}.desc.parquet"),
                ]
            )
            == 0
        )
    desc = read_descriptors(tmp_path / "cur.desc.parquet")
    fruits = pd.read_parquet(paths["cur"][1])
    assert desc.descriptors.shape == (len(fruits), 64) and np.isfinite(desc.descriptors).all()
    assert np.array_equal(desc.fruit_id, fruits["fruit_id"].to_numpy())
    out = tmp_path / "matches.parquet"
    assert (
        main(
            [
                "reid",
                "match",
                "--model",
                model,
                "--previous",
                str(tmp_path / "prev.desc.parquet"),
                "--current",
                str(tmp_path / "cur.desc.parquet"),
                "--out",
                str(out),
            ]
        )
        == 0
    )
    matches = read_matches(out)
    assert sorted(matches["fruit_id"]) == sorted(fruits["fruit_id"])
    chosen = matches["previous_fruit_id"].dropna()
    assert chosen.is_unique and chosen.isin(pd.read_parquet(paths["prev"][1])["fruit_id"]).all()
    assert matches["probability"].between(0, 1).all()
    for scores, method in (("priors", "priors"), ("network", "network")):
        out = tmp_path / f"{scores}.parquet"
        args = [
            "--previous",
            str(tmp_path / "prev.desc.parquet"),
            "--current",
            str(tmp_path / "cur.desc.parquet"),
        ]
        assert main(["reid", "match", "--scores", scores, "--model", model, *args, "--out", str(out)]) == 0
        matches = read_matches(out)
        assert sorted(matches["fruit_id"]) == sorted(fruits["fruit_id"])
        assert metadata_of(pq.read_table(out))["method"] == method
    # --assignment overrides the model's: the same choice as match() with that assignment.
    from fruitpipe.matcher.infer import match
    from fruitpipe.matcher.model import load_model

    prev, cur = (read_descriptors(tmp_path / f"{name}.desc.parquet") for name in ("prev", "cur"))
    loaded, _ = load_model(model)
    for assignment in ("greedy", "optimal"):
        out = tmp_path / f"{assignment}.parquet"
        given = ["--assignment", assignment, "--model", model, *args, "--out", str(out)]
        assert main(["reid", "match", *given]) == 0
        choice, _ = match(
            loaded, cur.descriptors, cur.centres, prev.descriptors, prev.centres, cur.summary, prev.summary,
            assignment=assignment,
        )  # fmt: skip
        expected = np.where(choice < 0, np.nan, prev.fruit_id[np.maximum(choice, 0)].astype(float))
        np.testing.assert_array_equal(read_matches(out)["previous_fruit_id"].to_numpy(), expected)


def test_cli_errors_name_the_file(tmp_path, capsys):
    bogus = tmp_path / "matcher.pt"
    bogus.write_text("not a model")
    code = main(
        [
            "reid",
            "describe",
            "--points",
            str(tmp_path / "p.parquet"),
            "--fruits",
            str(tmp_path / "f.parquet"),
            "--model",
            str(bogus),
            "--out",
            str(tmp_path / "d.parquet"),
        ]
    )
    err = capsys.readouterr().err.strip()
    assert code == 2 and err.count("\n") == 0 and str(bogus) in err and "not a readable matcher model" in err
    assert not (tmp_path / "d.parquet").exists()


def test_descriptor_table_round_trip_and_bad_file(tmp_path):
    from fruitpipe.errors import FruitpipeError
    from fruitpipe.matcher.descriptors import DescriptorTable, write_descriptors

    table = DescriptorTable(
        np.array([3, 7], np.uint32),
        np.array([[0.0, 1.0, 2.0], [3.0, 4.0, 5.0]]),
        np.array([[0.01, 40, 200, 50, 30], [0.02, 90, 60, 150, 40]], np.float32),
        np.arange(8, dtype=np.float32).reshape(2, 4),
    )
    write_descriptors(tmp_path / "d.parquet", table)
    back = read_descriptors(tmp_path / "d.parquet")
    assert np.array_equal(back.fruit_id, table.fruit_id) and np.array_equal(back.centres, table.centres)
    assert np.array_equal(back.summary, table.summary)
    assert np.array_equal(back.descriptors, table.descriptors)
    pd.DataFrame({"fruit_id": [1]}).to_parquet(tmp_path / "other.parquet")
    with pytest.raises(FruitpipeError, match="other.parquet: not a descriptor table"):
        read_descriptors(tmp_path / "other.parquet")
