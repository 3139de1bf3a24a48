"""Training: crops from the ``train`` sessions, checkpoint and bandwidth chosen on ``val``.

AdamW with ``lr0 · decay^epoch`` and gradient-norm clipping. With ``ema_decay`` above 0 the
weights that are scored and kept are an exponential moving average of the steps' weights
(buffers included): the preset's lr stays high to its last epoch, so the raw weights of any one
epoch are a noisy draw, and which one the single val week picks decided several PQ points on
held-out seasons. Every ``val_every`` epochs (and after the last) the whole ``val`` rows are
segmented exactly as at inference (tiles, mean shift, stitching) and the weights with the best
fruit PQ are kept. With those weights
the mean-shift bandwidth is then chosen from a grid, and the grid's scores are returned as
the bandwidth table (the paper's bandwidth ablation). Fine-tuning keeps the shipped
model's bandwidth (:func:`train_segmenter`).
"""

from __future__ import annotations

import copy
import pickle
import time
from dataclasses import dataclass, field

import numpy as np
import torch

from fruitpipe.errors import FruitpipeError, input_error
from fruitpipe.io.points import PointTable
from fruitpipe.log import log, progress
from fruitpipe.metrics.panoptic import PanopticEvaluator
from fruitpipe.segment.data import sample_batch, scene_from_points
from fruitpipe.segment.infer import TileOutput, cluster_and_stitch, predict_tiles, row_tiles, unit_metres
from fruitpipe.segment.loss import segmentation_loss
from fruitpipe.segment.model import PanopticNet
from fruitpipe.segment.settings import SegmentConfig, bandwidth_text, to_dict

FORMAT = "fruitpipe-segmenter/1"  # the checkpoint layout below; loaders refuse any other


@dataclass
class TrainResult:
    """What training produces: the checkpoint's content and the tables around it."""

    state_dict: dict
    config: SegmentConfig
    bandwidth: float
    epoch: int
    val_fruit_pq: float
    history: list[dict[str, float]] = field(default_factory=list)
    bandwidth_table: list[dict[str, float]] = field(default_factory=list)
    seconds: float = 0.0

    def checkpoint(self) -> dict:
        """Weights plus the configuration they were trained with."""
        return {
            "format": FORMAT,
            "state_dict": self.state_dict,
            "config": to_dict(self.config),
            "bandwidth": self.bandwidth,
            "epoch": self.epoch,
            "val_fruit_pq": self.val_fruit_pq,
            "history": self.history,
            "bandwidth_table": self.bandwidth_table,
            "train_seconds": self.seconds,
        }


@dataclass
class _ValRow:
    xyz: np.ndarray
    rgb: np.ndarray
    gt: np.ndarray
    u: np.ndarray
    tiles: list


def _val_rows(tables: list[PointTable], cfg: SegmentConfig) -> list[_ValRow]:
    rows = []
    for t in tables:
        u, tiles = row_tiles(t.xyz, cfg.infer)
        rows.append(_ValRow(t.xyz, t.rgb, t.instance, u, tiles))
    return rows


def _score(
    rows: list[_ValRow],
    outputs: list[list[TileOutput]],
    scales: list[float],
    bandwidth: float,
    cfg: SegmentConfig,
    min_points: int,
) -> PanopticEvaluator:
    ev = PanopticEvaluator(min_points=min_points)
    for row, out, scale in zip(rows, outputs, scales):
        instance, _ = cluster_and_stitch(row.u, out, bandwidth, cfg.infer, scale)
        ev.add(row.gt, instance)
    return ev


def _predict(net: PanopticNet, rows: list[_ValRow], cfg: SegmentConfig) -> list[list[TileOutput]]:
    """The network's outputs on every val row's tiles, with the preset's test-time views."""
    return [predict_tiles(net, r.xyz, r.rgb, r.tiles, cfg.infer.turns, cfg.infer.shifts) for r in rows]


def _val_pq(
    rows: list[_ValRow],
    outputs: list[list[TileOutput]],
    cfg: SegmentConfig,
    min_points: int,
    bandwidth: float,
) -> float:
    """Val fruit PQ of one checkpoint at ``bandwidth``."""
    scales = [unit_metres(out, cfg.infer) for out in outputs]
    return _score(rows, outputs, scales, bandwidth, cfg, min_points).scores()["fruit"].pq


def train_segmenter(
    train: list[PointTable],
    val: list[PointTable],
    cfg: SegmentConfig,
    min_points: int = 20,
    init: dict | None = None,
    init_bandwidth: float | None = None,
) -> TrainResult:
    """Train the network (see module doc); ``min_points`` is the evaluator's threshold.

    ``init`` (a state dict, e.g. the shipped model's) fine-tunes: training starts from it, and
    it is scored on val before the first epoch (epoch 0), so fine-tuning keeps it unless an
    epoch does better. ``init_bandwidth`` (the shipped model's, in the preset's unit) is then
    the bandwidth every checkpoint is scored at and the one kept: it was chosen on more rows
    than the row's val week, and on held-out seasons choosing it again on that one week cost
    more PQ than it won. The grid's table is still computed, for the record."""
    start = time.perf_counter()
    tc = cfg.train
    torch.manual_seed(tc.seed)
    rng = np.random.default_rng(tc.seed)
    scenes = [scene_from_points(t) for t in train]
    val_rows = _val_rows(val, cfg)
    net = PanopticNet(cfg.model)
    if init is not None:
        net.load_state_dict(init)
    scored = _averaged(net, tc.ema_decay)
    opt = torch.optim.AdamW(net.parameters(), lr=tc.lr, weight_decay=tc.weight_decay)
    schedule = torch.optim.lr_scheduler.ExponentialLR(opt, gamma=tc.lr_decay)
    best_state, best_pq, best_epoch = copy.deepcopy(net.state_dict()), -1.0, -1
    selection_bandwidth = cfg.infer.bandwidth if init_bandwidth is None else init_bandwidth
    history = []
    if init is not None and val_rows:
        net.eval()
        outputs = _predict(net, val_rows, cfg)
        best_pq = _val_pq(val_rows, outputs, cfg, min_points, selection_bandwidth)
        best_epoch = 0
        history.append({"epoch": 0, "val_fruit_PQ": 100 * best_pq})
        log.info("epoch 0 (the initial weights): val_fruit_PQ %.4g", 100 * best_pq)
    for epoch in range(tc.epochs):
        net.train()
        losses = []
        bar = progress(range(tc.steps_per_epoch), desc=f"epoch {epoch + 1}/{tc.epochs}")
        for _ in bar:
            b = sample_batch(scenes, tc.batch_size, tc.crop_width, tc.augment, rng)
            logits, offsets = net(torch.from_numpy(b.xyz), torch.from_numpy(b.rgb), torch.from_numpy(b.batch))
            terms = segmentation_loss(
                logits, offsets, torch.from_numpy(b.semantic), torch.from_numpy(b.offset), tc.loss
            )
            opt.zero_grad(set_to_none=True)
            terms["loss"].backward()
            torch.nn.utils.clip_grad_norm_(net.parameters(), tc.grad_clip)
            opt.step()
            if scored is not net:
                scored.update_parameters(net)
            losses.append({k: float(v.detach()) for k, v in terms.items()})
            if hasattr(bar, "set_postfix"):
                bar.set_postfix(loss=f"{losses[-1]['loss']:.3f}")
        schedule.step()
        record = {"epoch": epoch + 1, **{k: float(np.mean([step[k] for step in losses])) for k in losses[0]}}
        if val_rows and ((epoch + 1) % tc.val_every == 0 or epoch + 1 == tc.epochs):
            outputs = _predict(_module(scored), val_rows, cfg)
            pq = _val_pq(val_rows, outputs, cfg, min_points, selection_bandwidth)
            record["val_fruit_PQ"] = 100 * pq
            if pq > best_pq:
                best_state, best_pq, best_epoch = copy.deepcopy(_module(scored).state_dict()), pq, epoch + 1
        history.append(record)
        log.info(
            "epoch %d: %s", epoch + 1, ", ".join(f"{k} {v:.4g}" for k, v in record.items() if k != "epoch")
        )
    if best_epoch < 0:  # no validation session: keep the last weights
        best_state, best_epoch = copy.deepcopy(_module(scored).state_dict()), tc.epochs
    net.load_state_dict(best_state)
    bandwidth, table = (
        select_bandwidth(net, val_rows, cfg, min_points) if val_rows else (cfg.infer.bandwidth, [])
    )
    if init_bandwidth is not None:
        bandwidth = init_bandwidth
        unit = cfg.infer.bandwidth_unit
        log.info("fine-tuning keeps the shipped bandwidth %s", bandwidth_text(bandwidth, unit))
    return TrainResult(
        best_state,
        cfg,
        bandwidth,
        best_epoch,
        100 * max(best_pq, 0.0),
        history,
        table,
        time.perf_counter() - start,
    )


def inherited_bandwidth(
    path: str, start_cfg: SegmentConfig, start_bandwidth: float, cfg: SegmentConfig
) -> float | None:
    """The start model's bandwidth, for fine-tuning to score at and keep, or None.

    A bandwidth was chosen for one unit and one number of test-time turns: averaging views draws
    a fruit's predicted centres together, so the best bandwidth moves with them. When the
    preset differs in either, fine-tuning selects at the preset's bandwidth instead."""
    start, now = start_cfg.infer, cfg.infer
    if (start.bandwidth_unit, start.turns) == (now.bandwidth_unit, now.turns):
        return start_bandwidth
    log.info(
        "%s clusters in %s with %d turn(s), the preset in %s with %d: fine-tuning selects at the"
        " preset's bandwidth",
        path,
        start.bandwidth_unit,
        start.turns,
        now.bandwidth_unit,
        now.turns,
    )
    return None


def _averaged(net: PanopticNet, decay: float) -> torch.nn.Module:
    """The model whose weights are scored and kept: ``net`` itself, or its moving average."""
    if decay == 0:
        return net
    from torch.optim.swa_utils import AveragedModel, get_ema_multi_avg_fn

    averaged = AveragedModel(net, multi_avg_fn=get_ema_multi_avg_fn(decay), use_buffers=True)
    averaged.update_parameters(net)  # the first update copies: the average starts at the initial weights
    return averaged


def _module(scored: torch.nn.Module) -> torch.nn.Module:
    return getattr(scored, "module", scored)


def select_bandwidth(
    net: PanopticNet, val_rows: list[_ValRow], cfg: SegmentConfig, min_points: int
) -> tuple[float, list[dict]]:
    """The bandwidth of ``cfg.infer.bandwidth_grid`` with the best val fruit PQ, and the grid's
    table (fruit PQ, SQ, RQ, average PQ and clustering time per bandwidth)."""
    outputs = _predict(net, val_rows, cfg)
    scales = [unit_metres(out, cfg.infer) for out in outputs]
    table = []
    for bw in cfg.infer.bandwidth_grid:
        t0 = time.perf_counter()
        scores = _score(val_rows, outputs, scales, bw, cfg, min_points).scores()
        table.append(
            {
                "bandwidth": bw,
                "PQ": 100 * scores["fruit"].pq,
                "SQ": 100 * scores["fruit"].sq,
                "RQ": 100 * scores["fruit"].rq,
                "PQ_average": 100 * scores["average"].pq,
                "clustering_seconds": time.perf_counter() - t0,
            }
        )
    best = max(table, key=lambda r: r["PQ"])
    log.info(
        "bandwidth %s is the grid's best on val (fruit PQ %.2f)",
        bandwidth_text(best["bandwidth"], cfg.infer.bandwidth_unit),
        best["PQ"],
    )
    return float(best["bandwidth"]), table


def reselect_bandwidth(
    checkpoint: dict, val: list[PointTable], infer: dict, min_points: int = 20
) -> tuple[dict, list[dict]]:
    """The checkpoint with its weights unchanged and its bandwidth chosen anew on ``val`` in the
    unit, grid and test-time turns of ``infer`` (a preset's ``infer`` block): a trained network
    adopts a new unit or number of views without training. Returns the new checkpoint (the same
    for the same inputs, byte for byte once saved: its table leaves out the clustering times) and
    the grid's table."""
    from fruitpipe.segment.settings import segment_config

    net, cfg, _ = load_segmenter(checkpoint)
    config = to_dict(cfg)
    config["infer"] = {
        **config["infer"],
        **{k: infer[k] for k in ("bandwidth_unit", "bandwidth", "bandwidth_grid", "turns", "shifts")},
    }
    cfg = segment_config(config, "segment infer")
    bandwidth, table = select_bandwidth(net, _val_rows(val, cfg), cfg, min_points)
    untimed = [{k: v for k, v in row.items() if k != "clustering_seconds"} for row in table]
    return {**checkpoint, "format": FORMAT, "config": to_dict(cfg), "bandwidth": bandwidth,
            "bandwidth_table": untimed}, table  # fmt: skip


def load_segmenter(checkpoint: dict) -> tuple[PanopticNet, SegmentConfig, float]:
    """Rebuild the network from a checkpoint: ``(net in eval mode, config, bandwidth)``."""
    from fruitpipe.segment.settings import segment_config

    if checkpoint.get("format") != FORMAT:
        raise FruitpipeError(f"format {checkpoint.get('format')!r}, expected {FORMAT!r}")
    config = checkpoint["config"]
    if "bandwidth_unit" not in config["infer"]:  # written before the unit existed: metres
        config = {**config, "infer": {**config["infer"], "bandwidth_unit": "m"}}
    if "turns" not in config["infer"]:  # before test-time turns: its bandwidth was chosen on one view
        config = {**config, "infer": {**config["infer"], "turns": 1}}
    if "shifts" not in config["infer"]:  # before grid shifts: one voxel grid
        config = {**config, "infer": {**config["infer"], "shifts": 1}}
    if "position" not in config["model"]:  # before the choice: the tile-centred xyz
        config = {**config, "model": {**config["model"], "position": "tile"}}
    cfg = segment_config(config, "checkpoint config")
    net = PanopticNet(cfg.model)
    net.load_state_dict(checkpoint["state_dict"])
    net.eval()
    return net, cfg, float(checkpoint["bandwidth"])


def load_checkpoint(path: str) -> tuple[PanopticNet, SegmentConfig, float]:
    """:func:`load_segmenter` of a checkpoint file; a missing or foreign file is a user error."""
    try:
        checkpoint = torch.load(path, map_location="cpu", weights_only=True)
        return load_segmenter(checkpoint)
    except FileNotFoundError as exc:
        raise input_error(path, "no such file") from exc
    except FruitpipeError as exc:
        raise input_error(path, f"not a segmenter checkpoint of this version ({exc})") from exc
    except (KeyError, TypeError, RuntimeError, pickle.UnpicklingError, EOFError, AttributeError) as exc:
        first_line = (str(exc).strip().splitlines() or [""])[0][:120]
        raise input_error(path, f"not a segmenter checkpoint ({type(exc).__name__}: {first_line})") from exc


def check_fits(path: str, cfg: SegmentConfig, model: dict, key: str, whole: bool = False) -> None:
    """Refuse a checkpoint that does not fit the config's network block ``model`` (named ``key``):
    its voxel size (the scale the weights learned), or with ``whole`` every architecture knob
    (fine-tuning builds the config's network and loads the weights into it)."""
    trained = to_dict(cfg)["model"]
    names = sorted(model) if whole else ["voxel_size"]
    for name in names:
        if trained[name] != model[name]:
            raise input_error(path, f"model {name} {trained[name]}, but config {key}.{name} is {model[name]}")
