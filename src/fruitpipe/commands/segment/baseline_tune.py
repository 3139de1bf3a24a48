"""``fruitpipe segment baseline-tune``: tune the classical segmenter on val sessions (Optuna).

Reads ``segment.classical`` and ``segment.evaluate`` from ``--settings``; writes the best
parameters as JSON for ``fruitpipe segment baseline``, and optionally every trial as CSV.
"""

from __future__ import annotations

import argparse

from fruitpipe.settings import add_settings_argument

NAME = "baseline-tune"
HELP = "tune the classical segmenter on val sessions (Optuna)"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--val", nargs="+", required=True)
    add_settings_argument(parser, "segment.classical, segment.evaluate")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", required=True, help="tuned parameters (JSON)")
    parser.add_argument("--trials", help="CSV of every Optuna trial")
    parser.add_argument("--init", help="parameters to try first (a JSON of baseline-tune: fine-tuning)")


def run(args: argparse.Namespace) -> int:
    import dataclasses
    import json

    import pandas as pd

    from fruitpipe.io.atomic import atomic_path
    from fruitpipe.log import log, timed
    from fruitpipe.segment.classical import read_params, tune, voxel_features
    from fruitpipe.segment.predictions import labelled_points
    from fruitpipe.segment.settings import classical_config
    from fruitpipe.settings import read_settings

    section = read_settings(args.settings, "segment baseline-tune")["segment"]
    cfg = classical_config(section["classical"])
    start = read_params(args.init, cfg.voxel_size, "segment.classical.voxel_size")[0] if args.init else None
    sessions = []
    for path in args.val:
        t = labelled_points(path)
        sessions.append((voxel_features(t.xyz, t.rgb, cfg.voxel_size, cfg.neighbours), t.instance))
    with timed(f"Optuna, {cfg.n_trials} trials"):
        best, trials = tune(sessions, cfg.n_trials, args.seed, section["evaluate"]["min_points"], start)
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
    return 0
