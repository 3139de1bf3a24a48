"""``fruitpipe segment ...`` end to end on a toy row, and its one-line errors on bad input."""

import json

import numpy as np
import pandas as pd
import pytest
import torch
from test_segment_model import TINY, toy_row

from fruitpipe.cli import main
from fruitpipe.io.fruits import read_fruits
from fruitpipe.io.instances import read_instances, write_instances
from fruitpipe.io.points import PointTable, write_points


@pytest.fixture(autouse=True, scope="module")
def one_thread():
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)


@pytest.fixture(scope="module")
def rows(tmp_path_factory):
    folder = tmp_path_factory.mktemp("segment")
    paths = {}
    for name, seed in (("train", 0), ("val", 1), ("test", 2)):
        paths[name] = folder / f"{name}.parquet"
        write_points(paths[name], toy_row(seed))
    unlabelled = toy_row(3)
    paths["unlabelled"] = folder / "unlabelled.parquet"
    write_points(paths["unlabelled"], PointTable(unlabelled.xyz, unlabelled.rgb))
    return folder, paths


def test_train_infer_baseline_evaluate_report(rows):
    folder, p = rows
    preset = {**TINY, "train": {**TINY["train"], "epochs": 2, "steps_per_epoch": 2, "val_every": 1}}
    settings = json.dumps({"segment": {"preset": "test", "presets": {"test": preset}}})
    model, bw = folder / "segmenter.pt", folder / "bandwidth.csv"
    assert (
        main(
            [
                "segment",
                "train",
                "--train",
                str(p["train"]),
                "--val",
                str(p["val"]),
                "--settings",
                settings,
                "--out",
                str(model),
                "--bandwidth-table",
                str(bw),
            ]
        )
        == 0
    )
    assert list(pd.read_csv(bw)["bandwidth"]) == [0.01, 0.02]
    ckpt = torch.load(model, weights_only=True)
    assert ckpt["config"]["model"]["channels"] == TINY["model"]["channels"]
    outs = {}
    for name, extra in (
        ("minkpanoptic", ["segment", "infer", "--model", str(model), "--settings", settings]),
        ("classical", None),
    ):
        if extra is None:
            cls = folder / "classical.json"
            assert (
                main(
                    [
                        "segment",
                        "baseline-tune",
                        "--val",
                        str(p["val"]),
                        "--settings",
                        json.dumps({"segment": {"classical": {"n_trials": 4}}}),
                        "--out",
                        str(cls),
                        "--trials",
                        str(folder / "t.csv"),
                    ]
                )
                == 0
            )
            extra = ["segment", "baseline", "--params", str(cls)]
        inst, fruits = folder / f"{name}_inst.parquet", folder / f"{name}_fruits.parquet"
        assert (
            main(
                extra
                + [
                    "--points",
                    str(p["test"]),
                    "--name",
                    name,
                    "--out-instances",
                    str(inst),
                    "--out-fruits",
                    str(fruits),
                ]
            )
            == 0
        )
        instance, confidence = read_instances(inst, len(toy_row(2)))
        table = read_fruits(fruits)
        assert len(table) == len(np.unique(instance[instance > 0]))
        outs[name] = inst
    metrics = folder / "test.csv"
    assert (
        main(
            [
                "segment",
                "evaluate",
                "--points",
                str(p["test"]),
                "--session",
                "test",
                "--out",
                str(metrics),
                "--predictions",
            ]
            + [f"{k}={v}" for k, v in outs.items()]
        )
        == 0
    )
    frame = pd.read_csv(metrics)
    assert list(frame.columns) == ["session", "method", "class", "IoU", "RQ", "SQ", "PQ"]
    assert len(frame) == 6 and set(frame["method"]) == {"minkpanoptic", "classical"}
    assert frame["PQ"].between(0, 100).all()
    report = folder / "all.csv"
    assert main(["segment", "report", str(metrics), str(metrics), "--out", str(report)]) == 0
    assert len(pd.read_csv(report)) == 12


def test_bad_inputs_give_one_line_and_no_output(rows, capsys):
    folder, p = rows
    out = folder / "never.csv"
    short = folder / "short.parquet"
    write_instances(short, np.zeros(5, np.uint32), np.zeros(5, np.float32))
    cases = [
        (
            [
                "segment",
                "evaluate",
                "--points",
                str(p["test"]),
                "--session",
                "s",
                "--predictions",
                f"m={short}",
                "--out",
                str(out),
            ],
            "rows, but the point table has",
        ),
        (
            [
                "segment",
                "evaluate",
                "--points",
                str(p["unlabelled"]),
                "--session",
                "s",
                "--predictions",
                f"m={short}",
                "--out",
                str(out),
            ],
            "no ground-truth 'instance' column",
        ),
        (
            [
                "segment",
                "infer",
                "--model",
                str(p["test"]),
                "--points",
                str(p["test"]),
                "--name",
                "x",
                "--out-instances",
                str(out),
                "--out-fruits",
                str(out),
            ],
            "not a segmenter checkpoint",
        ),
        (
            ["segment", "infer", "--model", str(p["test"]), "--points", str(p["test"]), "--name", "x"]
            + ["--min-thickness", "1.5", "--out-instances", str(out), "--out-fruits", str(out)],
            "--min-thickness must be in [0, 1), got 1.5",
        ),
        (
            ["segment", "infer", "--model", str(p["test"]), "--points", str(p["test"]), "--name", "x"]
            + ["--max-piece-residual", "-0.5", "--out-instances", str(out), "--out-fruits", str(out)],
            "--max-piece-residual must be in [0, 1), got -0.5",
        ),
        (
            ["segment", "infer", "--model", str(p["test"]), "--points", str(p["test"]), "--name", "x"]
            + ["--min-confidence", "1", "--out-instances", str(out), "--out-fruits", str(out)],
            "--min-confidence must be in [0, 1), got 1.0",
        ),
        (
            ["segment", "infer", "--model", str(p["test"]), "--points", str(p["test"]), "--name", "x"]
            + ["--self-train-epochs", "-1", "--out-instances", str(out), "--out-fruits", str(out)],
            "--self-train-epochs / --self-train-lr: self-training epochs must be 0 or more, got -1",
        ),
        (
            ["segment", "infer", "--model", str(p["test"]), "--points", str(p["test"]), "--name", "x"]
            + ["--self-train-lr", "0", "--out-instances", str(out), "--out-fruits", str(out)],
            "--self-train-epochs / --self-train-lr: self-training lr must be positive, got 0",
        ),
        (
            [
                "segment",
                "train",
                "--train",
                str(p["train"]),
                "--settings",
                '{"segment": {"presets": {"cpu": {"model": {"voxel": 1}}}}}',
                "--out",
                str(out),
                "--bandwidth-table",
                str(out),
            ],
            "segment.presets.cpu.model: Additional properties are not allowed ('voxel' was unexpected)",
        ),
        (
            ["segment", "train", "--train", str(p["train"]), "--scratch-epochs", "2", "--scratch-lr", "0.01"]
            + ["--out", str(out), "--bandwidth-table", str(out)],
            "--scratch-epochs and --scratch-lr go together, with --init",
        ),
        (
            [
                "segment",
                "train",
                "--train",
                str(p["train"]),
                "--init",
                str(p["train"]),
                "--scratch-epochs",
                "2",
            ]
            + ["--scratch-lr", "-0.01", "--out", str(out), "--bandwidth-table", str(out)],
            "--scratch-epochs must be at least 1 and --scratch-lr positive, got 2 and -0.01",
        ),
    ]
    for argv, message in cases:
        assert main(argv) == 2
        err = capsys.readouterr().err.strip()
        assert len(err.splitlines()) == 1 and message in err, err
        assert not out.exists()


def test_config_presets_build_and_paper_preset_is_the_reference():
    from pathlib import Path

    import yaml

    from fruitpipe.segment.settings import classical_config, segment_config, select_preset
    from fruitpipe.settings import resolve

    config = yaml.safe_load((Path(__file__).parents[1] / "config" / "config.yaml").read_text())
    section = resolve(config)["segment"]
    assert select_preset(section)[0] == "cpu"
    built = {name: segment_config(values) for name, values in section["presets"].items()}
    paper = built["paper"]
    assert paper.model.channels == [32, 32, 64, 128, 256, 256, 128, 96, 96]
    assert paper.model.voxel_size == 0.0005 and paper.model.offset_channels == [96, 64, 32]
    assert (paper.train.loss.ce, paper.train.loss.lovasz, paper.train.loss.offset) == (2.0, 10.0, 10.0)
    assert built["cpu"].train.augment.scale == (0.97, 1.03)
    classical_config(section["classical"])


def test_bandwidth_is_chosen_anew_in_another_unit_with_the_weights_kept(rows, capsys):
    from fruitpipe.metrics.panoptic import PanopticEvaluator
    from fruitpipe.segment.infer import cluster_and_stitch, predict_tiles, row_tiles
    from fruitpipe.segment.predictions import labelled_points
    from fruitpipe.segment.train import load_checkpoint

    folder, p = rows
    preset = {**TINY, "train": {**TINY["train"], "epochs": 2, "steps_per_epoch": 2, "val_every": 1}}
    settings = json.dumps({"segment": {"preset": "test", "presets": {"test": preset}}})
    metres, table = folder / "in_metres.pt", folder / "in_metres.csv"
    train = ["segment", "train", "--train", str(p["train"]), "--val", str(p["val"]), "--settings", settings]
    assert main([*train, "--out", str(metres), "--bandwidth-table", str(table)]) == 0
    grid = [1.0, 1.5, 2.5]
    extents = {**preset, "infer": {**preset["infer"], "bandwidth_unit": "centre_extent", "bandwidth": 1.5,
                                   "bandwidth_grid": grid}}  # fmt: skip
    settings = json.dumps({"segment": {"preset": "test", "presets": {"test": extents}}})
    out, table = folder / "in_extents.pt", folder / "in_extents.csv"
    args = ["segment", "bandwidth", "--model", str(metres), "--val", str(p["val"]), "--settings", settings]
    assert main([*args, "--out", str(out), "--bandwidth-table", str(table)]) == 0
    again = folder / "again" / "in_extents.pt"
    again.parent.mkdir()
    assert main([*args, "--out", str(again), "--bandwidth-table", str(folder / "again.csv")]) == 0
    assert again.read_bytes() == out.read_bytes()  # the same checkpoint is the same file
    before, after = torch.load(metres, weights_only=True), torch.load(out, weights_only=True)
    assert before["state_dict"].keys() == after["state_dict"].keys()
    assert all(torch.equal(before["state_dict"][k], after["state_dict"][k]) for k in before["state_dict"])
    assert after["config"]["infer"]["bandwidth_unit"] == "centre_extent"
    assert after["config"]["model"] == before["config"]["model"]
    scores = pd.read_csv(table)
    assert list(scores["bandwidth"]) == grid
    assert after["bandwidth"] == scores["bandwidth"][scores["PQ"].idxmax()]
    # The table's PQ is what the network clustered at that many extents scores on val.
    net, cfg, _ = load_checkpoint(str(out))
    val = labelled_points(p["val"])
    u, tiles = row_tiles(val.xyz, cfg.infer)
    outputs = predict_tiles(net, val.xyz, val.rgb, tiles, cfg.infer.turns, cfg.infer.shifts)
    for bandwidth, pq in zip(scores["bandwidth"], scores["PQ"]):
        ev = PanopticEvaluator(min_points=20)
        ev.add(val.instance, cluster_and_stitch(u, outputs, bandwidth, cfg.infer)[0])
        assert 100 * ev.scores()["fruit"].pq == pytest.approx(pq, abs=1e-4)
    # The workflow's inference clusters with it, and reports the row's bandwidth in metres (every
    # segment kept: a network of a few steps is unsure of all of them).
    infer = ["segment", "infer", "--model", str(out), "--points", str(p["test"]), "--settings", settings]
    infer += ["--min-confidence", "0"]
    instances, fruits = folder / "extent_instances.parquet", folder / "extent_fruits.parquet"
    outputs = ["--name", "minkpanoptic", "--out-instances", str(instances), "--out-fruits", str(fruits)]
    assert main([*infer, *outputs]) == 0
    assert read_instances(instances)[0].max() > 0
    # Not a checkpoint: one line naming the file, nothing written.
    capsys.readouterr()
    never = folder / "never.pt"
    bad = ["segment", "bandwidth", "--model", str(p["val"]), "--val", str(p["val"]), "--settings", settings]
    assert main([*bad, "--out", str(never), "--bandwidth-table", str(folder / "never.csv")]) != 0
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and str(p["val"]) in err[0] and not never.exists()
