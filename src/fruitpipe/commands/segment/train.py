"""``fruitpipe segment train``: fit the sparse U-Net on train sessions, select it on val sessions.

Reads the selected preset and ``segment.evaluate`` from ``--settings``; writes the kept
checkpoint and the table of the mean-shift bandwidth grid on val. With ``--init`` it fine-tunes
that checkpoint, and with ``--scratch-epochs`` also trains from nothing and keeps the better on val
(:mod:`fruitpipe.segment.adapt`).
"""

from __future__ import annotations

import argparse

from fruitpipe.settings import add_settings_argument

NAME = "train"
HELP = "train the network (train sessions) and select it (val sessions)"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--train", nargs="+", required=True, help="point tables of the train sessions")
    parser.add_argument("--val", nargs="*", default=[], help="point tables of the val sessions")
    add_settings_argument(parser, "segment.preset, segment.presets, segment.evaluate")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--out", required=True, help="checkpoint to write (results/models/segmenter.pt)")
    parser.add_argument("--bandwidth-table", required=True, help="CSV of the bandwidth grid on val")
    parser.add_argument("--init", help="checkpoint to start from (fine-tuning, e.g. models/segmenter.pt)")
    parser.add_argument("--scratch-epochs", type=int, help="with --init: also train from nothing for this "
                        "many epochs (at --scratch-lr) and keep whichever scores better on val")  # fmt: skip
    parser.add_argument("--scratch-lr", type=float, help="lr0 of the training from nothing")


def check_scratch_length(args: argparse.Namespace) -> None:
    """Refuse a from-scratch length that is half given, without ``--init`` or not positive, before
    minutes of fine-tuning run into it."""
    from fruitpipe.errors import input_error

    epochs, lr = args.scratch_epochs, args.scratch_lr
    if epochs is None and lr is None:
        return
    if epochs is None or lr is None or not args.init:
        raise input_error("segment train", "--scratch-epochs and --scratch-lr go together, with --init")
    if epochs < 1 or lr <= 0:
        raise input_error("segment train", f"--scratch-epochs must be at least 1 and --scratch-lr positive, "
                          f"got {epochs} and {lr:g}")  # fmt: skip


def run(args: argparse.Namespace) -> int:
    import pandas as pd

    from fruitpipe.io.atomic import atomic_path
    from fruitpipe.log import log, timed
    from fruitpipe.segment.adapt import finetune_or_scratch, from_scratch
    from fruitpipe.segment.predictions import labelled_points
    from fruitpipe.segment.settings import bandwidth_text, segment_config, select_preset
    from fruitpipe.segment.train import check_fits, inherited_bandwidth, load_checkpoint, train_segmenter
    from fruitpipe.settings import read_settings
    from fruitpipe.torch_setup import configure_torch, save_torch

    section = read_settings(args.settings, "segment train")["segment"]
    name, preset = select_preset(section)
    cfg = segment_config(preset, f"segment.presets.{name}")
    cfg.train.seed = args.seed
    configure_torch(args.threads)
    check_scratch_length(args)
    init, init_bandwidth = None, None
    if args.init:
        start, start_cfg, start_bandwidth = load_checkpoint(args.init)
        check_fits(args.init, start_cfg, preset["model"], f"segment.presets.{name}.model", whole=True)
        init = start.state_dict()
        init_bandwidth = inherited_bandwidth(args.init, start_cfg, start_bandwidth, cfg)
    train = [labelled_points(p) for p in args.train]
    val = [labelled_points(p) for p in args.val]
    min_points = section["evaluate"]["min_points"]
    with timed(f"training on {len(train)} session(s), validating on {len(val)}"):
        if init is None:
            result = train_segmenter(train, val, cfg, min_points)
        else:
            scratch = None
            if args.scratch_epochs is not None:
                scratch = from_scratch(cfg, args.scratch_epochs, args.scratch_lr)
            result = finetune_or_scratch(train, val, cfg, scratch, min_points, init, init_bandwidth)
    unit = result.config.infer.bandwidth_unit
    log.info(
        "kept epoch %d (val fruit PQ %.2f), bandwidth %s, %.1f s",
        result.epoch,
        result.val_fruit_pq,
        bandwidth_text(result.bandwidth, unit),
        result.seconds,
    )
    save_torch(result.checkpoint(), args.out)
    for row in result.bandwidth_table:  # timings go to the log: the table must repeat byte for byte
        log.info(
            "bandwidth %s: fruit PQ %.2f, clustering %.2f s",
            bandwidth_text(row["bandwidth"], unit),
            row["PQ"],
            row["clustering_seconds"],
        )
    with atomic_path(args.bandwidth_table) as tmp:
        pd.DataFrame(result.bandwidth_table, columns=["bandwidth", "PQ", "SQ", "RQ", "PQ_average"]).to_csv(
            tmp, index=False, float_format="%.6g"
        )
    return 0
