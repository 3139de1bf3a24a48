"""``fruitpipe segment {train,infer,baseline-tune,baseline,evaluate,report}``: fruit instances.

``train`` fits the sparse U-Net on train sessions and picks checkpoint and bandwidth on val
sessions; ``infer`` segments a whole row; ``baseline-tune``/``baseline`` do the same for
the classical segmenter; ``evaluate`` scores a session's predictions (panoptic quality on
the stitched row) and ``report`` gathers the per-session scores into one table. Knobs come
as ``--settings`` (config layout, section ``segment``; see fruitpipe.settings): ``train`` reads
the selected preset and ``segment.evaluate``, ``infer`` the selected preset's tiles and
stitching, ``baseline-tune`` ``segment.classical`` and ``segment.evaluate``, ``evaluate`` the latter.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from fruitpipe.settings import add_settings_argument

NAME = "segment"
HELP = "fruit instance segmentation: train, infer, classical baseline, evaluate"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    sub = parser.add_subparsers(dest="action", metavar="ACTION", required=True)

    p = sub.add_parser("train", help="train the network (train sessions) and select it (val sessions)")
    p.add_argument("--train", nargs="+", required=True, help="point tables of the train sessions")
    p.add_argument("--val", nargs="*", default=[], help="point tables of the val sessions")
    add_settings_argument(p, "segment.preset, segment.presets, segment.evaluate")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--threads", type=int, default=1)
    p.add_argument("--out", required=True, help="checkpoint to write (results/models/segmenter.pt)")
    p.add_argument("--bandwidth-table", required=True, help="CSV of the bandwidth grid on val")
    p.set_defaults(action_run=_train)

    p = sub.add_parser("infer", help="segment a whole row with the trained network")
    p.add_argument("--model", required=True)
    p.add_argument("--points", required=True)
    add_settings_argument(p, "segment.preset, segment.presets (the preset's infer block)")
    p.add_argument("--threads", type=int, default=1)
    _add_outputs(p)
    p.set_defaults(action_run=_infer)

    p = sub.add_parser("baseline-tune", help="tune the classical segmenter on val sessions (Optuna)")
    p.add_argument("--val", nargs="+", required=True)
    add_settings_argument(p, "segment.classical, segment.evaluate")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", required=True, help="tuned parameters (JSON)")
    p.add_argument("--trials", help="CSV of every Optuna trial")
    p.set_defaults(action_run=_baseline_tune)

    p = sub.add_parser("baseline", help="segment a row with the tuned classical segmenter")
    p.add_argument("--params", required=True, help="JSON written by baseline-tune")
    p.add_argument("--points", required=True)
    _add_outputs(p)
    p.set_defaults(action_run=_baseline)

    p = sub.add_parser("evaluate", help="panoptic scores of a session's predictions")
    p.add_argument("--points", required=True, help="point table with ground-truth instance")
    p.add_argument("--predictions", nargs="+", required=True, metavar="METHOD=PATH")
    p.add_argument("--session", required=True)
    add_settings_argument(p, "segment.evaluate")
    p.add_argument("--out", required=True)
    p.set_defaults(action_run=_evaluate)

    p = sub.add_parser("report", help="gather per-session scores into one table")
    p.add_argument("inputs", nargs="+")
    p.add_argument("--out", required=True, help="results/segmentation_metrics.csv")
    p.set_defaults(action_run=_report)


def _add_outputs(p: argparse.ArgumentParser) -> None:
    p.add_argument("--name", required=True, help="segmenter name (minkpanoptic, classical)")
    p.add_argument("--out-instances", required=True)
    p.add_argument("--out-fruits", required=True)


def run(args: argparse.Namespace) -> int:
    return int(args.action_run(args) or 0)


def _labelled(path: str):
    from fruitpipe.errors import input_error
    from fruitpipe.io.points import read_points

    table = read_points(path)
    if table.instance is None:
        raise input_error(path, "no ground-truth 'instance' column (needed for training or evaluation)")
    return table


def _write_predictions(args: argparse.Namespace, points, instance, confidence, extra: dict) -> None:
    from fruitpipe.io.fruits import fruits_from_points, write_fruits
    from fruitpipe.io.instances import write_instances
    from fruitpipe.log import log

    meta = {"segmenter": args.name, "points": args.points, **extra}
    write_instances(args.out_instances, instance, confidence, meta)
    fruits = fruits_from_points(points.xyz, points.rgb, instance, confidence)
    write_fruits(args.out_fruits, fruits, meta)
    log.info("%s: %d fruit in %d points", args.points, len(fruits), len(points))


def _train(args: argparse.Namespace) -> None:
    import pandas as pd
    import torch

    from fruitpipe.io.atomic import atomic_path
    from fruitpipe.log import log, timed
    from fruitpipe.segment.settings import segment_config, select_preset
    from fruitpipe.segment.train import train_segmenter
    from fruitpipe.settings import read_settings
    from fruitpipe.torch_setup import configure_torch

    section = read_settings(args.settings, "segment train")["segment"]
    name, preset = select_preset(section)
    cfg = segment_config(preset, f"segment.presets.{name}")
    cfg.train.seed = args.seed
    configure_torch(args.threads)
    train = [_labelled(p) for p in args.train]
    val = [_labelled(p) for p in args.val]
    with timed(f"training on {len(train)} session(s), validating on {len(val)}"):
        result = train_segmenter(train, val, cfg, section["evaluate"]["min_points"])
    log.info(
        "kept epoch %d (val fruit PQ %.2f), bandwidth %.4g m, %.1f s",
        result.epoch,
        result.val_fruit_pq,
        result.bandwidth,
        result.seconds,
    )
    with atomic_path(args.out) as tmp:
        torch.save(result.checkpoint(), tmp)
    for row in result.bandwidth_table:  # timings go to the log: the table must repeat byte for byte
        log.info(
            "bandwidth %.4g m: fruit PQ %.2f, clustering %.2f s",
            row["bandwidth"],
            row["PQ"],
            row["clustering_seconds"],
        )
    with atomic_path(args.bandwidth_table) as tmp:
        pd.DataFrame(result.bandwidth_table, columns=["bandwidth", "PQ", "SQ", "RQ", "PQ_average"]).to_csv(
            tmp, index=False, float_format="%.6g"
        )


def _infer(args: argparse.Namespace) -> None:
    import dataclasses

    from fruitpipe.io.points import read_points
    from fruitpipe.log import log, timed
    from fruitpipe.segment.infer import segment_row
    from fruitpipe.segment.settings import select_preset
    from fruitpipe.segment.train import load_checkpoint
    from fruitpipe.settings import read_settings
    from fruitpipe.torch_setup import configure_torch

    configure_torch(args.threads)
    net, cfg, bandwidth = load_checkpoint(args.model)
    _, preset = select_preset(read_settings(args.settings, "segment infer")["segment"])
    # Tiles and stitching come from the settings (they may change without retraining); the
    # mean-shift bandwidth is the one the checkpoint's validation chose.
    infer = dataclasses.replace(cfg.infer, **{key: preset["infer"][key] for key in INFER_OVERRIDES})
    points = read_points(args.points)
    with timed(f"segmenting {len(points)} points"):
        pred = segment_row(net, points.xyz, points.rgb, infer, bandwidth)
    log.info("network %.2f s, clustering %.2f s", pred.network_seconds, pred.clustering_seconds)
    _write_predictions(args, points, pred.instance, pred.confidence, {"bandwidth": str(bandwidth)})


INFER_OVERRIDES = ("tile_width", "tile_overlap", "seam_margin", "min_cluster_points")


def _baseline_tune(args: argparse.Namespace) -> None:
    import dataclasses
    import json

    import pandas as pd

    from fruitpipe.io.atomic import atomic_path
    from fruitpipe.log import log, timed
    from fruitpipe.segment.classical import tune, voxel_features
    from fruitpipe.segment.settings import classical_config
    from fruitpipe.settings import read_settings

    section = read_settings(args.settings, "segment baseline-tune")["segment"]
    cfg = classical_config(section["classical"])
    sessions = []
    for path in args.val:
        t = _labelled(path)
        sessions.append((voxel_features(t.xyz, t.rgb, cfg.voxel_size, cfg.neighbours), t.instance))
    with timed(f"Optuna, {cfg.n_trials} trials"):
        best, trials = tune(sessions, cfg.n_trials, args.seed, section["evaluate"]["min_points"])
    score = max(t["fruit_PQ"] for t in trials)
    log.info("classical baseline: val fruit PQ %.2f with %s", score, best)
    with atomic_path(args.out) as tmp:
        tmp.write_text(
            json.dumps(
                {
                    "params": dataclasses.asdict(best),
                    "voxel_size": cfg.voxel_size,
                    "neighbours": cfg.neighbours,
                    "val_fruit_PQ": score,
                },
                indent=1,
            )
        )
    if args.trials:
        with atomic_path(args.trials) as tmp:
            pd.DataFrame(trials).to_csv(tmp, index=False, float_format="%.6g")


def _baseline(args: argparse.Namespace) -> None:
    import json

    from fruitpipe.errors import input_error
    from fruitpipe.io.points import read_points
    from fruitpipe.log import timed
    from fruitpipe.segment.classical import ClassicalParams, segment_classical

    try:
        saved = json.loads(Path(args.params).read_text())
        params = ClassicalParams(**saved["params"])
        voxel_size, neighbours = float(saved["voxel_size"]), int(saved["neighbours"])
    except FileNotFoundError as exc:
        raise input_error(args.params, "no such file") from exc
    except (ValueError, KeyError, TypeError) as exc:
        raise input_error(args.params, f"not a classical-baseline parameter file ({exc})") from exc
    points = read_points(args.points)
    with timed(f"classical segmentation of {len(points)} points"):
        instance, confidence = segment_classical(points.xyz, points.rgb, params, voxel_size, neighbours)
    _write_predictions(args, points, instance, confidence, {})


def _evaluate(args: argparse.Namespace) -> None:
    import pandas as pd

    from fruitpipe.errors import FruitpipeError
    from fruitpipe.io.atomic import atomic_path
    from fruitpipe.io.instances import read_instances
    from fruitpipe.log import log
    from fruitpipe.metrics.panoptic import panoptic_scores, scores_rows
    from fruitpipe.settings import read_settings

    min_points = read_settings(args.settings, "segment evaluate")["segment"]["evaluate"]["min_points"]
    points = _labelled(args.points)
    rows = []
    for spec in args.predictions:
        method, sep, path = spec.partition("=")
        if not sep or not method or not path:
            raise FruitpipeError(f"--predictions: expected METHOD=PATH, got {spec!r}")
        instance, _ = read_instances(path, len(points))
        scores = panoptic_scores(points.instance, instance, min_points)
        rows += scores_rows(scores, session=args.session, method=method)
        log.info(
            "%s %s: fruit PQ %.2f, background IoU %.2f",
            args.session,
            method,
            100 * scores["fruit"].pq,
            100 * scores["background"].iou,
        )
    with atomic_path(args.out) as tmp:
        pd.DataFrame(rows, columns=METRIC_COLUMNS).to_csv(tmp, index=False, float_format="%.4f")


METRIC_COLUMNS = ["session", "method", "class", "IoU", "RQ", "SQ", "PQ"]


def _report(args: argparse.Namespace) -> None:
    import pandas as pd

    from fruitpipe.io.atomic import atomic_path
    from fruitpipe.io.csv_tables import read_csv_table

    frames = []
    for path in args.inputs:
        frame = read_csv_table(path, METRIC_COLUMNS, "segmentation metrics table", text=("session",))
        frames.append(frame[METRIC_COLUMNS])
    with atomic_path(args.out) as tmp:
        pd.concat(frames, ignore_index=True).to_csv(tmp, index=False, float_format="%.4f")
