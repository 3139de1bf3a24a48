"""``fruitpipe reid match``: link a session's fruit to the previous session's with the trained matcher.

``fruitpipe reid match --model MODEL --previous DESC --current DESC --out MATCHES`` reads
the descriptor tables ``fruitpipe reid describe`` wrote. ``--scores`` picks the read-out:
``fused`` (default; method ``attention``: learned logit and both priors), ``priors`` (method
``priors``: the trained spatial and summary priors alone, no network) or ``network`` (the
learned logit alone, for benchmarks); each uses its own calibrated no-match bias.
``--assignment`` (``optimal`` or ``greedy``) overrides the one the model was saved with, so a
shipped model follows config ``matcher.network.assignment`` too.
"""

from __future__ import annotations

import argparse

NAME = "match"
HELP = "match a session to the previous one with the trained matcher"
#: The method each read-out's matches are recorded as.
METHODS = {"fused": "attention", "priors": "priors", "network": "network"}


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--model", required=True, help="trained model (results/models/matcher.pt)")
    parser.add_argument("--previous", required=True, help="previous session's descriptor table")
    parser.add_argument("--current", required=True, help="current session's descriptor table")
    parser.add_argument("--out", required=True, help="matches table to write")
    parser.add_argument("--threads", type=int, default=1, help="torch CPU threads (default 1)")
    parser.add_argument(
        "--scores",
        choices=tuple(METHODS),
        default="fused",
        help="fused (attention, default), priors (the fitted priors alone) or network (learned logit alone)",
    )
    parser.add_argument(
        "--assignment",
        choices=("optimal", "greedy"),
        help="one-to-one choice from the probabilities (default: the model's matcher.network.assignment)",
    )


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
    method = METHODS[args.scores]
    _log_centre(model, current, previous, args.scores)
    with timed(f"{method} matching of {len(current)} to {len(previous)} fruit"):
        choice, probability = match(
            model,
            current.descriptors,
            current.centres,
            previous.descriptors,
            previous.centres,
            current.summary,
            previous.summary,
            args.scores,
            args.assignment,
        )
    prev_ids = chosen_ids(choice, previous.fruit_id).astype(float)
    prev_ids[prev_ids == 0] = -1
    matches = matches_frame(current.fruit_id, prev_ids, probability)
    write_matches(
        args.out,
        matches,
        {"method": method, "model": args.model, "previous": args.previous, "current": args.current},
    )
    log.info("%d of %d fruit matched, written to %s", int((prev_ids >= 0).sum()), len(matches), args.out)
    return 0


def _log_centre(model, current, previous, scores: str) -> None:
    """Log the summary prior's centre this pair is scored with, and where it came from."""
    import torch

    from fruitpipe.log import log

    matcher = model.matcher
    if scores == "network" or matcher.summary_weight is None or not len(current) or not len(previous):
        return
    q_xyz = torch.tensor(current.centres, dtype=torch.float32)
    c_xyz = torch.tensor(previous.centres, dtype=torch.float32)
    as_summary = lambda a: torch.tensor(a, dtype=torch.float32)  # noqa: E731
    centre, confident = matcher.centre_for(
        torch.cdist(q_xyz, c_xyz), as_summary(current.summary), as_summary(previous.summary)
    )
    fitted = centre is matcher.summary_centre
    log.info(
        "summary prior centre %s (%s%s)",
        ", ".join(f"{v:+.3f}" for v in centre.tolist()),
        "the training pair's" if fitted else "this pair's",
        "" if confident is None else f", {confident} confident pairs",
    )
