"""``fruitpipe reid describe``: one learned descriptor per fruit of a session.

``fruitpipe reid describe --points POINTS --fruits FRUITS --model MODEL --out DESCRIPTORS``
cuts each fruit's support cloud from the session's points (radius and voxel size as the
model was trained) and encodes it with the model's sparse-conv encoder; the fruit's
centre and summary (size, point count, mean colour) are copied alongside.
"""

from __future__ import annotations

import argparse

from fruitpipe.settings import add_settings_argument

NAME = "describe"
HELP = "learned fruit descriptors of a session (results/descriptors/{instances}/{session}.parquet)"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--points", required=True, help="the session's point table")
    parser.add_argument(
        "--fruits", required=True, help="the session's fruit table (ground truth or predicted)"
    )
    parser.add_argument("--model", required=True, help="trained model (results/models/matcher.pt)")
    parser.add_argument("--out", required=True, help="descriptor table to write")
    parser.add_argument("--seed", type=int, default=0, help="seed of the support subsampling (default 0)")
    parser.add_argument("--chunk", type=int, default=1024, help="fruit encoded at once (default 1024)")
    parser.add_argument("--threads", type=int, default=1, help="torch CPU threads (default 1)")
    add_settings_argument(parser, "matcher.support, matcher.network (checked against the model's)")


def run(args: argparse.Namespace) -> int:
    import numpy as np

    from fruitpipe.errors import FruitpipeError
    from fruitpipe.io.fruits import read_fruits
    from fruitpipe.io.points import read_points
    from fruitpipe.log import log, timed
    from fruitpipe.matcher.descriptors import DescriptorTable, write_descriptors
    from fruitpipe.matcher.infer import describe
    from fruitpipe.matcher.model import check_fits, load_model
    from fruitpipe.matcher.summary import fruit_summary
    from fruitpipe.settings import read_settings
    from fruitpipe.torch_setup import configure_torch

    if args.chunk < 1 or args.threads < 1:
        raise FruitpipeError(f"--chunk and --threads must be >= 1, got {args.chunk} and {args.threads}")
    configure_torch(args.threads)
    model, _ = load_model(args.model)
    section = read_settings(args.settings, "reid describe")["matcher"]
    check_fits(args.model, model, section["support"], section["network"])
    points = read_points(args.points)
    fruits = read_fruits(args.fruits)
    centres = fruits[["x", "y", "z"]].to_numpy(dtype=np.float64)
    with timed(f"descriptors of {len(fruits)} fruit"):
        desc = describe(model, points.xyz, points.rgb, centres, args.seed, args.chunk)
    table = DescriptorTable(
        fruits["fruit_id"].to_numpy(dtype=np.uint32), centres, fruit_summary(fruits), desc
    )
    write_descriptors(
        args.out,
        table,
        {
            "points": args.points,
            "fruits": args.fruits,
            "model": args.model,
            **{f"support_{k}": v for k, v in model.support.to_dict().items()},
        },
    )
    log.info("%d descriptors written to %s", len(table), args.out)
    return 0
