"""The segmenter adapted to one labelled row of a site the pretraining never saw.

usage: python benchmarks/foreign_site.py [--sites 4] [--rows 4] [--row-length 1.0] [--first-site 0]
                                         [--epochs E] [--lr LR] [--val-every V]
                                         [--model models/segmenter.pt]

On members of the season family (``family_finetune.py``) fine-tuning has little to add: the
shipped model was trained on rows of the same generator. A user's row differs from every
pretraining row, and that is where one labelled week should pay. This script draws sites of the
independent generator of ``foreign_row.py``: a site is one draw of what a row draws as a whole
(plant spacing, leaves, leaflet size and colour, fruit count, size and red: ``row_draws``) and of
its scanner's angular step, distance, height and range noise. The rows of a site share these and
differ in every plant, fruit, ripeness, tripod place and light, as the weeks of one greenhouse
row do. Row 0 trains and row 1 selects, as a season's labelled pair does in ``models: finetune``
(config ``models.finetune``: its epochs and lr0, the shipped weights scored first, the shipped
bandwidth kept; ``--epochs``, ``--lr`` and ``--val-every`` replace its length, lr0 and selection
interval), and the preset is trained from nothing on the same rows; rows 2 onwards are scored.
Prints fruit PQ per site of the shipped, the fine-tuned (epoch kept) and the new weights, with
their val PQ, and of the one val keeps, as ``models.finetune.segment_scratch`` does.
"""

from __future__ import annotations

import argparse
import dataclasses

import numpy as np
from checkpoint import ROOT, config_and_checkpoint, config_self_training, config_shape
from family_finetune import fruit_pq, trained, training_settings
from foreign_row import SITE_SCANNER, plant_row, row_draws, scan, scanner_draws

from fruitpipe.io.points import PointTable
from fruitpipe.segment.adapt import better_on_val, kept_val_pq
from fruitpipe.segment.train import train_segmenter
from fruitpipe.torch_setup import configure_torch


def site_rows(site: int, rows: int, length: float) -> list[PointTable]:
    """Rows 0..rows-1 of ``site``, labelled; the site's draws come from its own stream."""
    rng = np.random.default_rng([site, 0])
    plants = row_draws(rng)
    scanner = {k: v for k, v in scanner_draws(rng, length).items() if k in SITE_SCANNER}
    tables = []
    for k in range(1, rows + 1):
        row_rng = np.random.default_rng([site, k])
        surfaces, _ = plant_row(length, row_rng, **plants)
        row = scan(surfaces, length, row_rng, **scanner)
        tables.append(PointTable(row.xyz, row.rgb, instance=row.instance))
    return tables


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sites", type=int, default=4)
    parser.add_argument("--rows", type=int, default=4, help="rows per site (at least 3)")
    parser.add_argument("--row-length", type=float, default=1.0)
    parser.add_argument("--first-site", type=int, default=0)
    parser.add_argument("--epochs", type=int, help="fine-tuning epochs instead of models.finetune's")
    parser.add_argument("--lr", type=float, help="fine-tuning lr0 instead of models.finetune's")
    parser.add_argument("--val-every", type=int, help="epochs between selections instead of the preset's")
    parser.add_argument("--model", default=str(ROOT / "models" / "segmenter.pt"))
    parser.add_argument("--threads", type=int, default=2)
    args = parser.parse_args()
    if args.sites < 1 or args.rows < 3 or args.row_length <= 0:
        parser.error("--sites must be at least 1, --rows at least 3 and --row-length positive")
    config, shipped, shipped_cfg, bandwidth = config_and_checkpoint(parser, args.model)
    configure_torch(args.threads)
    min_points = config["segment"]["evaluate"]["min_points"]
    shape, plan = config_shape(config), config_self_training(config)
    scratch_cfg, tune_cfg = training_settings(config)
    given = {"epochs": args.epochs, "lr": args.lr, "val_every": args.val_every}
    train_cfg = dataclasses.replace(tune_cfg.train, **{k: v for k, v in given.items() if v is not None})
    tune_cfg = dataclasses.replace(tune_cfg, train=train_cfg)
    t = tune_cfg.train
    print(f"fine-tuning: {t.epochs} epochs at lr0 {t.lr:g}, selection every {t.val_every}")
    start = {k: v.clone() for k, v in shipped.state_dict().items()}
    scores = []
    print("site  scored fruit  shipped  fine-tuned (epoch, val)  scratch (val)  kept on val")
    for site in range(args.first_site, args.first_site + args.sites):
        tables = site_rows(site, args.rows, args.row_length)
        train, val, scored = tables[:1], tables[1:2], tables[2:]
        fruit = sum(int((np.unique(t.instance[t.instance > 0], return_counts=True)[1] >= min_points).sum())
                    for t in scored)  # fmt: skip
        row = [fruit_pq(shipped, shipped_cfg, bandwidth, scored, min_points, shape, plan)]
        tuned = train_segmenter(train, val, tune_cfg, min_points, init=start, init_bandwidth=bandwidth)
        fresh = train_segmenter(train, val, scratch_cfg, min_points)
        kept = better_on_val(tuned, fresh)
        for r in (tuned, fresh, kept):
            row.append(fruit_pq(trained(r, r.config), r.config, r.bandwidth, scored, min_points, shape, plan))
        line = f"{site:4d}  {fruit:12d}  {row[0]:7.1f}  {row[1]:8.1f} ({tuned.epoch:2d}, "
        line += f"{kept_val_pq(tuned):4.1f})  {row[2]:7.1f} ({kept_val_pq(fresh):4.1f})  {row[3]:11.1f}"
        print(line, flush=True)
        scores.append(row)
    print("mean                " + "  ".join(f"{v:7.1f}" for v in np.mean(scores, axis=0)))


if __name__ == "__main__":
    main()
