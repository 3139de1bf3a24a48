"""The shipped segmenter on held-out family members, in memory: fruit PQ without the workflow.

usage: python benchmarks/family_segment.py [--model models/segmenter.pt] [--seasons 6] [--sessions 5]
                                           [--min-thickness T] [--max-piece-residual R]
                                           [--min-confidence C]

Each of the first K ``test`` members (docs/synth.md) is generated at the pretraining's size and
its weeks 3 onwards are segmented on the generated points put in the row frame by their true pose
(no registration, no files), so that two checkpoints can be compared on the same scans in
minutes. Prints per season the fruit PQ over the scored weeks and the predicted segments, then
the mean over seasons and the pooled PQ. ``benchmarks/reid_family.py`` scores the whole workflow.
"""

from __future__ import annotations

import argparse
import dataclasses

import numpy as np
from checkpoint import ROOT, add_shape_arguments, config_and_checkpoint, scan_rules, segment_scan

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
    add_shape_arguments(parser)
    args = parser.parse_args()
    if args.seasons < 1 or args.sessions < 3:
        parser.error("--seasons must be at least 1 and --sessions at least 3")
    config, net, cfg, bandwidth = config_and_checkpoint(parser, args.model)
    min_points = config["segment"]["evaluate"]["min_points"]
    shape, plan = scan_rules(parser, args, config)
    pooled, scores = PanopticEvaluator(min_points=min_points), []
    print("season  fruit PQ  segments")
    for seed in role_seeds("test", args.seasons):
        params, season_seed = member_params(str(seed), "test", config["pretrain"]["preset"])
        params = dataclasses.replace(params, **config["pretrain"]["overrides"], n_sessions=args.sessions)
        evaluator, segments = PanopticEvaluator(min_points=min_points), 0
        for session in generate_season(params, season_seed).sessions[2:]:
            points = session.points()
            xyz = to_frame(session.to_row, points.xyz)
            pred = segment_scan(net, cfg, xyz, points.rgb, bandwidth, shape, plan)
            for e in (evaluator, pooled):
                e.add(points.instance, pred.instance)
            segments += len(np.unique(pred.instance[pred.instance > 0]))
        scores.append(100 * evaluator.scores()["fruit"].pq)
        print(f"{seed}  {scores[-1]:8.1f}  {segments:8d}", flush=True)
    print(f"mean {np.mean(scores):.1f}, pooled {100 * pooled.scores()['fruit'].pq:.1f}")


if __name__ == "__main__":
    main()
