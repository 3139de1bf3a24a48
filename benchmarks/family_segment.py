"""The shipped segmenter on held-out family members, in memory: fruit PQ without the workflow.

usage: python benchmarks/family_segment.py [--model models/segmenter.pt] [--seasons 6] [--sessions 5]
                                           [--role test|tune] [--min-thickness T]
                                           [--max-piece-residual R] [--min-confidence C]
                                           [--self-train-epochs E]

Each of the first K ``test`` members (docs/synth.md; ``--role tune``: the members the settings are
chosen on) is generated at the pretraining's size and its weeks 3 onwards are segmented on the
generated points put in the row frame by their true pose (no registration, no files), so that
two checkpoints can be compared on the same scans in minutes. Prints per season the fruit PQ
over the scored weeks and the predicted segments, then the mean over seasons and the pooled PQ;
with self-training, the PQ of the first pass beside it, per scan too.
``benchmarks/reid_family.py`` scores the whole workflow.
"""

from __future__ import annotations

import argparse
import dataclasses

import numpy as np
from checkpoint import ROOT, add_shape_arguments, config_and_checkpoint, scan_rules, segment_passes, written

from fruitpipe.metrics.panoptic import PanopticEvaluator
from fruitpipe.synth import role_seeds
from fruitpipe.synth.family import member_params
from fruitpipe.synth.scanner import to_frame
from fruitpipe.synth.season import generate_season


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--model", default=str(ROOT / "models" / "segmenter.pt"))
    parser.add_argument("--seasons", type=int, default=6)
    parser.add_argument("--sessions", type=int, default=5, help="weeks per season (at least 3)")
    parser.add_argument("--role", choices=("test", "tune"), default="test", help="which members")
    add_shape_arguments(parser)
    args = parser.parse_args()
    if args.seasons < 1 or args.sessions < 3:
        parser.error("--seasons must be at least 1 and --sessions at least 3")
    config, net, cfg, bandwidth = config_and_checkpoint(parser, args.model)
    min_points = config["segment"]["evaluate"]["min_points"]
    shape, plan = scan_rules(parser, args, config)
    passes = ("first", "final")
    pooled = {p: PanopticEvaluator(min_points=min_points) for p in passes}
    scores = {p: [] for p in passes}
    print("season  fruit PQ  segments" + "  (first pass PQ)" * bool(plan.epochs))
    for seed in role_seeds(args.role, args.seasons):
        params, season_seed = member_params(str(seed), args.role, config["pretrain"]["preset"])
        params = dataclasses.replace(params, **config["pretrain"]["overrides"], n_sessions=args.sessions)
        evaluators, segments = {p: PanopticEvaluator(min_points=min_points) for p in passes}, 0
        for week, session in enumerate(generate_season(params, season_seed).sessions[2:], start=3):
            points = session.points()
            xyz = to_frame(session.to_row, points.xyz)
            first, adapted = segment_passes(net, cfg, xyz, points.rgb, bandwidth, shape, plan)
            final = written((first, adapted))
            for name, pred in zip(passes, (first, final)):
                for e in (evaluators[name], pooled[name]):
                    e.add(points.instance, pred.instance)
            segments += len(np.unique(final.instance[final.instance > 0]))
            if adapted is not None:
                once, again = (fruit_pq(points.instance, p.instance, min_points) for p in (first, adapted))
                print(f"  week{week}: {again:.1f} ({once:.1f})", flush=True)
        for name in passes:
            scores[name].append(100 * evaluators[name].scores()["fruit"].pq)
        first_pass = f"  ({scores['first'][-1]:.1f})" if plan.epochs else ""
        print(f"{seed}  {scores['final'][-1]:8.1f}  {segments:8d}{first_pass}", flush=True)
    summary = {p: (np.mean(scores[p]), 100 * pooled[p].scores()["fruit"].pq) for p in passes}
    print("mean {:.1f}, pooled {:.1f}".format(*summary["final"]))
    if plan.epochs:
        print("first pass: mean {:.1f}, pooled {:.1f}".format(*summary["first"]))


def fruit_pq(truth: np.ndarray, predicted: np.ndarray, min_points: int) -> float:
    """Fruit PQ (percent) of one scan."""
    evaluator = PanopticEvaluator(min_points=min_points)
    evaluator.add(truth, predicted)
    return 100 * evaluator.scores()["fruit"].pq


if __name__ == "__main__":
    main()
