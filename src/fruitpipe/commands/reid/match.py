"""``fruitpipe reid match``: link a session's fruit to the previous session's with the trained matcher.

``fruitpipe reid match --model MODEL --previous DESC --current DESC --out MATCHES`` reads
the descriptor tables ``fruitpipe reid describe`` wrote; the method is ``attention``.
"""

from __future__ import annotations

import argparse

NAME = "match"
HELP = "match a session to the previous one with the trained matcher"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--model", required=True, help="trained model (results/models/matcher.pt)")
    parser.add_argument("--previous", required=True, help="previous session's descriptor table")
    parser.add_argument("--current", required=True, help="current session's descriptor table")
    parser.add_argument("--out", required=True, help="matches table to write")
    parser.add_argument("--threads", type=int, default=1, help="torch CPU threads (default 1)")


def run(args: argparse.Namespace) -> int:
    from fruitpipe.errors import FruitpipeError
    from fruitpipe.torch_setup import configure_torch

    if args.threads < 1:
        raise FruitpipeError(f"--threads must be >= 1, got {args.threads}")
    configure_torch(args.threads)
    from fruitpipe.io.matches import matches_frame, write_matches
    from fruitpipe.log import log, timed
    from fruitpipe.matcher.descriptors import read_descriptors
    from fruitpipe.matcher.infer import chosen_ids, match
    from fruitpipe.matcher.model import load_model

    model, _ = load_model(args.model)
    previous = read_descriptors(args.previous)
    current = read_descriptors(args.current)
    for path, table in ((args.previous, previous), (args.current, current)):
        if len(table) and table.descriptors.shape[1] != model.matcher.config.descriptor_dim:
            from fruitpipe.errors import input_error

            raise input_error(
                path,
                f"descriptors have {table.descriptors.shape[1]} values, the model "
                f"expects {model.matcher.config.descriptor_dim} (describe with this model)",
            )
    with timed(f"attention matching of {len(current)} to {len(previous)} fruit"):
        choice, probability = match(
            model,
            current.descriptors,
            current.centres,
            previous.descriptors,
            previous.centres,
            current.summary,
            previous.summary,
        )
    prev_ids = chosen_ids(choice, previous.fruit_id).astype(float)
    prev_ids[prev_ids == 0] = -1
    matches = matches_frame(current.fruit_id, prev_ids, probability)
    write_matches(
        args.out,
        matches,
        {"method": "attention", "model": args.model, "previous": args.previous, "current": args.current},
    )
    log.info("%d of %d fruit matched, written to %s", int((prev_ids >= 0).sum()), len(matches), args.out)
    return 0
