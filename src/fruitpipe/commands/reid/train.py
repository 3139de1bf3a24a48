"""``fruitpipe reid train``: train encoder and matcher on labelled session pairs.

``fruitpipe reid train --previous-points P.. --previous-fruits F.. --current-points P..
--current-fruits F.. --out MODEL`` trains on the given pairs (ground-truth fruit), split
80/20 along the row, and keeps the best validation mF1. The hyper-parameters come as
``--settings`` (config layout, section ``matcher``: support, network, train, augment);
missing ones take the config schema's defaults.
"""

from __future__ import annotations

import argparse
import dataclasses

from fruitpipe.settings import add_settings_argument

NAME = "train"
HELP = "train encoder + matcher on labelled session pairs"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    for side in ("previous", "current"):
        parser.add_argument(
            f"--{side}-points",
            nargs="+",
            required=True,
            help=f"{side} session's point table, one per training pair",
        )
        parser.add_argument(
            f"--{side}-fruits",
            nargs="+",
            required=True,
            help=f"{side} session's ground-truth (or tied) fruit table, one per training pair",
        )
    parser.add_argument("--out", required=True, help="model file to write (results/models/matcher.pt)")
    parser.add_argument("--summary", help="JSON file with the validation figures of the run")
    parser.add_argument("--threads", type=int, default=1, help="torch CPU threads (default 1)")
    add_settings_argument(parser, "reid (support, matcher, train, augment)")
    parser.add_argument("--train-seed", type=int, default=0, help="seed of the training (default 0)")
    parser.add_argument("--init", help="model to start from (fine-tuning, e.g. models/matcher.pt)")


def run(args: argparse.Namespace) -> int:
    from fruitpipe.errors import FruitpipeError
    from fruitpipe.torch_setup import configure_torch

    if args.threads < 1:
        raise FruitpipeError(f"--threads must be >= 1, got {args.threads}")
    configure_torch(args.threads)
    return _train(args)


def _settings(args: argparse.Namespace):
    from fruitpipe.errors import FruitpipeError
    from fruitpipe.matcher.settings import MatcherAugmentation, MatcherTraining, NetworkConfig, SupportConfig
    from fruitpipe.settings import build, read_settings

    section = read_settings(args.settings, "reid train")["matcher"]
    support = build(SupportConfig, section["support"], "matcher.support")
    matcher = build(NetworkConfig, section["network"], "matcher.network")
    augment = build(MatcherAugmentation, section["augment"], "matcher.augment")
    train = build(MatcherTraining, {**section["train"], "seed": args.train_seed}, "matcher.train")
    train = dataclasses.replace(train, augment=augment)
    if support.radius <= 0 or support.voxel_size <= 0 or support.max_points < 1:
        raise FruitpipeError("support radius and voxel size must be > 0 and max points >= 1")
    if matcher.match_radius <= 0 or matcher.model_dim % matcher.heads:
        raise FruitpipeError("match radius must be > 0 and model dim a multiple of heads")
    if train.steps < 1 or train.lr <= 0 or not 0 < train.val_fraction < 1:
        raise FruitpipeError("train steps must be >= 1, lr > 0 and val fraction in (0, 1)")
    return support, matcher, train


def _load_session(points_path: str, fruits_path: str, support, seed: int):
    import numpy as np

    from fruitpipe.io.fruits import read_fruits
    from fruitpipe.io.points import read_points
    from fruitpipe.matcher.data import SessionFruits
    from fruitpipe.matcher.summary import fruit_summary
    from fruitpipe.matcher.support import extract_supports

    points = read_points(points_path)
    fruits = read_fruits(fruits_path)
    centres = fruits[["x", "y", "z"]].to_numpy(dtype=np.float64)
    supports = extract_supports(points.xyz, points.rgb, centres, support.radius, support.max_points, seed)
    return SessionFruits(
        fruits["fruit_id"].to_numpy(dtype=np.int64), centres, supports, fruit_summary(fruits)
    )


def _train(args: argparse.Namespace) -> int:
    import json

    from fruitpipe.errors import FruitpipeError
    from fruitpipe.io.atomic import atomic_path
    from fruitpipe.log import log, timed
    from fruitpipe.matcher.data import Pair
    from fruitpipe.matcher.model import check_fits, load_model, save_model
    from fruitpipe.matcher.train import train_model

    lists = [args.previous_points, args.previous_fruits, args.current_points, args.current_fruits]
    if len({len(x) for x in lists}) != 1:
        raise FruitpipeError(
            "give one --previous-points, --previous-fruits, --current-points and "
            "--current-fruits entry per training pair"
        )
    support, matcher, train = _settings(args)
    init = None
    if args.init:
        init, _ = load_model(args.init)
        check_fits(args.init, init, support.to_dict(), matcher.to_dict())
    with timed("support clouds of the training pairs"):
        pairs = [
            Pair.of_sessions(
                _load_session(pp, pf, support, train.seed), _load_session(cp, cf, support, train.seed)
            )
            for pp, pf, cp, cf in zip(*lists)
        ]
    with timed(f"training the matcher for {train.steps} steps"):
        try:
            model, info = train_model(pairs, support, matcher, train, init=init)
        except ValueError as exc:
            raise FruitpipeError(str(exc)) from exc
    info["pairs"] = [
        {"previous": pf, "current": cf} for pf, cf in zip(args.previous_fruits, args.current_fruits)
    ]
    save_model(args.out, model, info)
    log.info(
        "best validation mF1 %.3f at step %d (at step 0: %.3f); model written to %s",
        info["best_val_mF1"],
        info["best_step"],
        info["initial_val_mF1"],
        args.out,
    )
    if args.summary:
        record = {
            "support": support.to_dict(),
            "matcher": matcher.to_dict(),
            "train": dataclasses.asdict(train),
            **info,
        }
        with atomic_path(args.summary) as tmp:
            tmp.write_text(json.dumps(record, indent=2) + "\n")
    return 0
