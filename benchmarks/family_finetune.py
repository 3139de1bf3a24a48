"""The segmenter fine-tuned on a season's first labelled pair, in memory: is it better than shipped?

usage: python benchmarks/family_finetune.py [--model models/segmenter.pt] [--seasons 6] [--sessions 5]
                                            [--role test|tune] [--both-weeks] [--scratch] [--foreign]

Each of the first K members of ``--role`` (docs/synth.md) is generated at the pretraining's size
and put in the row frame by its true pose, as ``family_segment.py`` does. The shipped model is
fine-tuned as the workflow's ``models: finetune`` does (config ``models.finetune``: its epochs and
lr0, the preset's other knobs, the shipped bandwidth kept; week1 trains, week2 selects, the
shipped weights scored first), and fruit PQ of weeks 3 onwards is printed per season for the
shipped and the fine-tuned weights. ``--both-weeks`` fine-tunes on week1 and week2 and keeps the
last weights (no selection); ``--scratch`` also trains the preset from nothing on the pair, as
``models: train`` does, and says which of the two val keeps (``models.finetune.segment_scratch``).
``--foreign``: the first K seasons of ``foreign_season.py`` (an independent generator, 1 m rows)
instead of members of the family.
The workflow's figures come from ``reid_family.py``; this one takes minutes.
"""

from __future__ import annotations

import argparse
import dataclasses

import numpy as np
from checkpoint import (
    ROOT,
    config_and_checkpoint,
    config_self_training,
    config_shape,
    segment_passes,
    written,
)
from foreign_season import season_weeks

from fruitpipe.io.points import PointTable
from fruitpipe.metrics.panoptic import PanopticEvaluator
from fruitpipe.segment.adapt import better_on_val, kept_val_pq
from fruitpipe.segment.model import PanopticNet
from fruitpipe.segment.selftrain import SelfTraining
from fruitpipe.segment.settings import SegmentConfig, segment_config, select_preset
from fruitpipe.segment.train import TrainResult, train_segmenter
from fruitpipe.synth import role_seeds
from fruitpipe.synth.family import member_params
from fruitpipe.synth.scanner import to_frame
from fruitpipe.synth.season import generate_season
from fruitpipe.torch_setup import configure_torch


def season_tables(seed: int, role: str, config: dict, sessions: int) -> list[PointTable]:
    """Every week of member ``seed`` in the row frame, labelled."""
    params, season_seed = member_params(str(seed), role, config["pretrain"]["preset"])
    params = dataclasses.replace(params, **config["pretrain"]["overrides"], n_sessions=sessions)
    tables = []
    for session in generate_season(params, season_seed).sessions:
        points = session.points()
        tables.append(PointTable(to_frame(session.to_row, points.xyz), points.rgb, instance=points.instance))
    return tables


def fruit_pq(
    net: PanopticNet,
    cfg: SegmentConfig,
    bandwidth: float,
    tables: list[PointTable],
    min_points: int,
    shape: tuple[float, float, float],
    plan: SelfTraining,
) -> float:
    """Fruit PQ (%) of ``tables`` pooled, leaf blades left out, pieces joined and unsure segments
    left out (``shape``: :func:`checkpoint.config_shape`), each self-trained by ``plan``, as
    ``fruitpipe segment infer`` does."""
    evaluator = PanopticEvaluator(min_points=min_points)
    for table in tables:
        pred = written(segment_passes(net, cfg, table.xyz, table.rgb, bandwidth, shape, plan))
        evaluator.add(table.instance, pred.instance)
    return 100 * evaluator.scores()["fruit"].pq


def training_settings(config: dict) -> tuple[SegmentConfig, SegmentConfig]:
    """(from scratch, fine-tuning): the preset's settings, and the same at ``models.finetune``'s
    epochs and lr0, as ``models: train`` and ``models: finetune`` train."""
    section, budget = config["segment"], config["models"]["finetune"]
    name, preset = select_preset(section)
    scratch = segment_config(preset, f"segment.presets.{name}")
    train = dataclasses.replace(scratch.train, epochs=budget["segment_epochs"], lr=budget["segment_lr"])
    return scratch, dataclasses.replace(scratch, train=train)


def trained(result: TrainResult, cfg: SegmentConfig) -> PanopticNet:
    """The network of a training result, in eval mode."""
    net = PanopticNet(cfg.model)
    net.load_state_dict(result.state_dict)
    return net.eval()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--model", default=str(ROOT / "models" / "segmenter.pt"))
    parser.add_argument("--seasons", type=int, default=6)
    parser.add_argument("--sessions", type=int, default=5, help="weeks per season (at least 3)")
    parser.add_argument("--role", choices=("test", "tune"), default="test")
    parser.add_argument("--both-weeks", action="store_true", help="train on week1+2, keep the last")
    parser.add_argument("--scratch", action="store_true", help="also train from nothing on the pair")
    parser.add_argument("--foreign", action="store_true", help="seasons of foreign_season.py instead")
    parser.add_argument("--threads", type=int, default=2)
    args = parser.parse_args()
    if args.seasons < 1 or args.sessions < 3:
        parser.error("--seasons must be at least 1 and --sessions at least 3")
    config, shipped, shipped_cfg, bandwidth = config_and_checkpoint(parser, args.model)
    configure_torch(args.threads)
    min_points = config["segment"]["evaluate"]["min_points"]
    shape, plan = config_shape(config), config_self_training(config)
    scratch_cfg, tune_cfg = training_settings(config)
    start = {k: v.clone() for k, v in shipped.state_dict().items()}
    rows = []
    print(
        "season  shipped  fine-tuned (epoch kept)"
        + ("  scratch  (val fine-tuned / scratch: kept)" if args.scratch else "")
    )
    for seed in range(args.seasons) if args.foreign else role_seeds(args.role, args.seasons):
        if args.foreign:
            weeks = season_weeks(seed, args.sessions, 1.0)
            tables = [PointTable(w.xyz, w.rgb, instance=w.instance) for w in weeks]
        else:
            tables = season_tables(seed, args.role, config, args.sessions)
        scored = tables[2:]
        train, val = (tables[:2], []) if args.both_weeks else (tables[:1], tables[1:2])
        row = [fruit_pq(shipped, shipped_cfg, bandwidth, scored, min_points, shape, plan)]
        result = train_segmenter(train, val, tune_cfg, min_points, init=start, init_bandwidth=bandwidth)
        row.append(fruit_pq(trained(result, tune_cfg), tune_cfg, bandwidth, scored, min_points, shape, plan))
        line = f"{seed}  {row[0]:7.1f}  {row[1]:10.1f} ({result.epoch})"
        if args.scratch:
            fresh = train_segmenter(tables[:1], tables[1:2], scratch_cfg, min_points)
            fresh_net = trained(fresh, scratch_cfg)
            row.append(fruit_pq(fresh_net, scratch_cfg, fresh.bandwidth, scored, min_points, shape, plan))
            kept = "scratch" if better_on_val(result, fresh) is fresh else "fine-tuned"
            line += f"  {row[2]:7.1f}  (val {kept_val_pq(result):.1f} / {kept_val_pq(fresh):.1f}: {kept})"
        rows.append(row)
        print(line, flush=True)
    print("mean    " + "  ".join(f"{v:7.1f}" for v in np.mean(rows, axis=0)))


if __name__ == "__main__":
    main()
