"""``fruitpipe models install``: copy pretrained models into models/ and write their model cards.

The last job of ``snakemake pretrain``. Each model is copied atomically with its card
(``NAME.md``); the record lists what was installed with its digest.
"""

from __future__ import annotations

import argparse

NAME = "install"
HELP = "install pretrained models into a folder, with a model card each"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--segmenter", required=True, help="segmenter checkpoint")
    parser.add_argument(
        "--bandwidth", required=True, help="the segmenter's bandwidth table on the tune members"
    )
    parser.add_argument("--classical", required=True, help="tuned classical parameters (JSON)")
    parser.add_argument("--matcher", required=True, help="matcher model")
    parser.add_argument("--matcher-summary", required=True, help="the matcher's training summary (JSON)")
    parser.add_argument("--nn", required=True, help="nearest-neighbour threshold (JSON)")
    parser.add_argument(
        "--heldout-previous",
        nargs="*",
        default=[],
        help="ground-truth fruit, previous side of held-out pairs",
    )
    parser.add_argument(
        "--heldout-current", nargs="*", default=[], help="ground-truth fruit, current side of held-out pairs"
    )
    parser.add_argument(
        "--settings", required=True, help="JSON: the seed, pretrain, segment, matcher and baselines sections"
    )
    parser.add_argument("--code", nargs="+", required=True, help="source files the training ran")
    parser.add_argument("--out-dir", required=True, help="folder to install into (models/)")
    parser.add_argument("--record", required=True, help="JSON record of the installed files")


def run(args: argparse.Namespace) -> int:
    import json
    import shutil
    from pathlib import Path

    import pandas as pd

    from fruitpipe.baselines.tune import pooled_mf1, read_threshold
    from fruitpipe.errors import FruitpipeError
    from fruitpipe.io.atomic import atomic_path
    from fruitpipe.io.fruits import read_fruits
    from fruitpipe.log import log
    from fruitpipe.modelcard import code_digest, file_digest, git_commit, model_card
    from fruitpipe.segment.settings import bandwidth_text

    settings = json.loads(args.settings)
    pretrain, segment = settings["pretrain"], settings["segment"]
    if len(args.heldout_previous) != len(args.heldout_current):
        raise FruitpipeError("give one --heldout-previous and --heldout-current table per held-out pair")
    members = (
        f"family members {pretrain['train_members']} (role train) learn, "
        f"{pretrain['tune_members']} (role tune) select; preset {pretrain['preset']} "
        f"with {pretrain['overrides']}, seed {settings['seed']}"
    )
    code = {"commit": git_commit(Path(args.code[0]).parent), "digest": code_digest(args.code)}
    segmenter_scores = pd.read_csv(args.bandwidth)
    classical = json.loads(Path(args.classical).read_text())
    matcher = json.loads(Path(args.matcher_summary).read_text())
    threshold = read_threshold(Path(args.nn))
    heldout = [(read_fruits(p), read_fruits(c)) for p, c in zip(args.heldout_previous, args.heldout_current)]
    nn_heldout = f"{100 * pooled_mf1(heldout, threshold):.1f}" if heldout else "not measured"
    # The settings the models were trained with: the config's, with the pretraining's length.
    preset = segment["presets"][segment["preset"]]
    preset["train"]["epochs"] = pretrain["segment_epochs"]
    settings["matcher"]["train"]["steps"] = pretrain["matcher_steps"]
    cards = {
        "segmenter.pt": (
            args.segmenter,
            "minkpanoptic sparse U-Net (semantic + offset heads, mean shift)",
            "The shipped network of `models.segmenter: pretrained` and the start of `finetune`.",
            {"seasons": members},
            {"segment": {"preset": segment["preset"], "presets": {segment["preset"]: preset}}},
            [
                (
                    f"fruit PQ on the tune members, bandwidth "
                    f"{bandwidth_text(row.bandwidth, preset['infer']['bandwidth_unit'])}",
                    f"{row.PQ:.1f}",
                )
                for row in segmenter_scores.itertuples()
            ],
        ),
        "classical.json": (
            args.classical,
            "classical segmenter (colour/geometry rules + DBSCAN, Optuna-tuned)",
            "The shipped rules of `models.classical: pretrained`, the first trial of `finetune`.",
            {"seasons": members.replace("learn, ", "are not used, ")},
            {"segment": {"classical": segment["classical"]}},
            [("fruit PQ on the tune members (tuned on them)", f"{classical['val_fruit_PQ']:.1f}")],
        ),
        "matcher.pt": (
            args.matcher,
            "learned matcher (sparse encoder, attention, fused priors)",
            "The shipped matcher of `models.matcher: pretrained` and the start of `finetune`.",
            {
                "seasons": members,
                "training pairs": len(matcher.get("pairs", [])),
                "steps": pretrain["matcher_steps"],
            },
            {"matcher": settings["matcher"]},
            [
                (
                    "validation mF1 (the held-out strip of every training pair)",
                    f"{100 * matcher['best_val_mF1']:.1f}",
                )
            ],
        ),
        "nn_threshold.json": (
            args.nn,
            "nearest-neighbour threshold (Optuna-tuned epsilon)",
            "The shipped epsilon of `models.nn: pretrained`, the first trial of `finetune`.",
            {"seasons": members, "epsilon": f"{threshold:.4f} m"},
            {"baselines": {"nn": settings["baselines"]["nn"]}},
            [(f"mF1 on the {len(heldout)} pairs of the tune members (ground-truth fruit)", nn_heldout)],
        ),
    }
    out_dir = Path(args.out_dir)
    record = {}
    for name, (source, title, purpose, training, section, scores) in cards.items():
        target = out_dir / name
        with atomic_path(target) as tmp:
            shutil.copyfile(source, tmp)
        card = model_card(title, target, purpose, training, section, code, scores)
        with atomic_path(target.with_suffix(".md")) as tmp:
            tmp.write_text(card)
        record[name] = {"source": source, "sha256": file_digest(target)}
        log.info("installed %s (%s)", target, record[name]["sha256"][:16])
    with atomic_path(args.record) as tmp:
        tmp.write_text(json.dumps(record, indent=2, sort_keys=True) + "\n")
    return 0
