"""``fruitpipe segment bandwidth``: choose a trained segmenter's mean-shift bandwidth anew.

The weights stay as they are; the bandwidth is chosen on the ``--val`` sessions from the
selected preset's ``bandwidth_grid``, in its ``bandwidth_unit``. A network trained with its
bandwidth in one unit so adopts another (the shipped segmenter, trained in metres, clusters in
centre extents: docs/models.md), and a row's labelled week can re-tune the clustering in
seconds where training takes minutes.
"""

from __future__ import annotations

import argparse

from fruitpipe.settings import add_settings_argument

NAME = "bandwidth"
HELP = "choose a trained segmenter's mean-shift bandwidth anew on labelled sessions"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--model", required=True, help="segmenter checkpoint (e.g. models/segmenter.pt)")
    parser.add_argument("--val", nargs="+", required=True, help="point tables of labelled sessions")
    add_settings_argument(parser, "segment.preset, segment.presets (the preset's infer), segment.evaluate")
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--out", required=True, help="checkpoint to write: its weights, the new bandwidth")
    parser.add_argument("--bandwidth-table", required=True, help="CSV of the bandwidth grid on val")


def run(args: argparse.Namespace) -> int:
    import pandas as pd
    import torch

    from fruitpipe.io.atomic import atomic_path
    from fruitpipe.log import log
    from fruitpipe.segment.predictions import labelled_points
    from fruitpipe.segment.settings import bandwidth_text, select_preset
    from fruitpipe.segment.train import check_fits, load_checkpoint, reselect_bandwidth
    from fruitpipe.settings import read_settings
    from fruitpipe.torch_setup import configure_torch, save_torch

    configure_torch(args.threads)
    section = read_settings(args.settings, "segment bandwidth")["segment"]
    name, preset = select_preset(section)
    _, cfg, before = load_checkpoint(args.model)  # refuses what is not a segmenter checkpoint
    check_fits(args.model, cfg, preset["model"], f"segment.presets.{name}.model")
    checkpoint = torch.load(args.model, map_location="cpu", weights_only=True)
    val = [labelled_points(p) for p in args.val]
    chosen, table = reselect_bandwidth(checkpoint, val, preset["infer"], section["evaluate"]["min_points"])
    unit = chosen["config"]["infer"]["bandwidth_unit"]
    log.info(
        "bandwidth %s (was %s)",
        bandwidth_text(chosen["bandwidth"], unit),
        bandwidth_text(before, cfg.infer.bandwidth_unit),
    )
    save_torch(chosen, args.out)
    with atomic_path(args.bandwidth_table) as tmp:
        pd.DataFrame(table, columns=["bandwidth", "PQ", "SQ", "RQ", "PQ_average"]).to_csv(
            tmp, index=False, float_format="%.6g"
        )
    return 0
