"""The classical baseline segmenter: colour and geometry rules, then Euclidean clustering.

It plays the part the paper gives Superpoint Transformer: a comparison row, and a second
source of fruit tables for the re-identification evaluation. Everything runs on occupied
voxels (mean colour, centroid): a voxel is a fruit candidate when it is curved enough and
either red, or pale and not green, or — for green fruit, which colour cannot tell from
leaves — strongly curved. Candidates are grouped with DBSCAN and small groups dropped. The
thresholds are tuned on the ``val`` sessions by Optuna (TPE, seeded) for fruit PQ.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np
from scipy.spatial import cKDTree

from fruitpipe.errors import input_error
from fruitpipe.geometry.voxel_grid import occupied_voxels, voxel_means
from fruitpipe.metrics.panoptic import PanopticEvaluator


@dataclass
class ClassicalParams:
    """Rule thresholds and clustering knobs (the Optuna search space is :data:`SEARCH_SPACE`)."""

    red_min: float = 0.2  # (r - g) / (r + g + b)
    green_max: float = 0.02  # excess green (2g - r - b) / (r + g + b) of a pale fruit
    bright_min: float = 0.55  # max(r, g, b) / 255 of a pale fruit
    variation_min: float = 0.01  # surface variation every fruit voxel needs
    variation_green_min: float = 0.2  # surface variation that admits any colour
    eps: float = 0.008  # DBSCAN radius, metres
    min_samples: int = 3  # DBSCAN core-point neighbours (voxels)
    min_points: int = 30  # smallest fruit kept, points


SEARCH_SPACE: dict[str, tuple[float, float]] = {
    "red_min": (0.0, 0.4),
    "green_max": (-0.2, 0.2),
    "bright_min": (0.2, 0.95),
    "variation_min": (0.0, 0.08),
    "variation_green_min": (0.02, 0.34),
    "eps": (0.003, 0.02),
    "min_samples": (1, 10),
    "min_points": (5, 120),
}


@dataclass
class VoxelFeatures:
    """Per-voxel colour and geometry of one point set, and the point-to-voxel map."""

    centroid: np.ndarray  # (M, 3)
    count: np.ndarray  # (M,) points per voxel
    redness: np.ndarray
    excess_green: np.ndarray
    brightness: np.ndarray
    variation: np.ndarray  # smallest covariance eigenvalue / their sum, of k neighbours
    inverse: np.ndarray  # (N,) voxel of each point


def voxel_features(xyz: np.ndarray, rgb: np.ndarray, voxel_size: float, neighbours: int) -> VoxelFeatures:
    """Colour indices and surface variation of every occupied voxel."""
    voxels, inverse = occupied_voxels(xyz, voxel_size)
    m = len(voxels)
    centroid = voxel_means(xyz, inverse, m)
    colour = voxel_means(rgb.astype(np.float64), inverse, m)
    total = colour.sum(axis=1) + 1.0
    k = min(neighbours, m)
    _, nn = cKDTree(centroid).query(centroid, k=k)
    nn = nn.reshape(m, k)
    local = centroid[nn] - centroid[nn].mean(axis=1, keepdims=True)
    eig = np.linalg.eigvalsh(np.einsum("mki,mkj->mij", local, local) / k)
    return VoxelFeatures(
        centroid=centroid,
        count=np.bincount(inverse, minlength=m),
        redness=(colour[:, 0] - colour[:, 1]) / total,
        excess_green=(2 * colour[:, 1] - colour[:, 0] - colour[:, 2]) / total,
        brightness=colour.max(axis=1) / 255.0,
        variation=eig[:, 0] / np.maximum(eig.sum(axis=1), 1e-18),
        inverse=inverse,
    )


def candidate_voxels(f: VoxelFeatures, p: ClassicalParams) -> np.ndarray:
    """The colour/geometry rule: which voxels may belong to a fruit."""
    red = f.redness >= p.red_min
    pale = (f.excess_green <= p.green_max) & (f.brightness >= p.bright_min)
    shaped = f.variation >= p.variation_green_min
    return (f.variation >= p.variation_min) & (red | pale | shaped)


def segment_features(f: VoxelFeatures, p: ClassicalParams) -> np.ndarray:
    """Per-point instance ids (uint32, 0 = background) from precomputed voxel features."""
    from sklearn.cluster import DBSCAN

    cand = np.flatnonzero(candidate_voxels(f, p))
    voxel_instance = np.zeros(len(f.centroid), np.uint32)
    if len(cand):
        labels = DBSCAN(eps=p.eps, min_samples=int(p.min_samples)).fit_predict(f.centroid[cand])
        ok = labels >= 0
        if ok.any():
            ids, inv = np.unique(labels[ok], return_inverse=True)
            size = np.bincount(inv, weights=f.count[cand[ok]], minlength=len(ids))
            keep = size >= p.min_points
            new_id = np.cumsum(keep).astype(np.uint32) * keep
            voxel_instance[cand[ok]] = new_id[inv]
    return voxel_instance[f.inverse]


def segment_classical(
    xyz: np.ndarray, rgb: np.ndarray, p: ClassicalParams, voxel_size: float, neighbours: int
) -> tuple[np.ndarray, np.ndarray]:
    """``(instance uint32, confidence float32)`` per point; rules give no graded score, so
    confidence is 1 on fruit and 0 elsewhere."""
    instance = segment_features(voxel_features(xyz, rgb, voxel_size, neighbours), p)
    return instance, (instance > 0).astype(np.float32)


def tune(
    sessions: list[tuple[VoxelFeatures, np.ndarray]],
    n_trials: int,
    seed: int,
    min_points: int = 20,
    start: ClassicalParams | None = None,
) -> tuple[ClassicalParams, list[dict[str, float]]]:
    """Optuna search of :data:`SEARCH_SPACE` maximising pooled fruit PQ over ``sessions``
    (each: features, ground-truth instance ids). Returns the best params and every trial.

    ``start`` (e.g. the shipped, pretrained parameters) is tried first after the defaults, so
    fine-tuning never ends below it on these sessions."""
    import optuna

    def objective(trial: optuna.Trial) -> float:
        values = {}
        for name, (lo, hi) in SEARCH_SPACE.items():
            if name in ("min_samples", "min_points"):
                values[name] = trial.suggest_int(name, int(lo), int(hi))
            else:
                values[name] = trial.suggest_float(name, lo, hi)
        params = ClassicalParams(**values)
        ev = PanopticEvaluator(min_points=min_points)
        for features, gt in sessions:
            ev.add(gt, segment_features(features, params))
        return ev.scores()["fruit"].pq

    optuna.logging.set_verbosity(optuna.logging.WARNING)
    study = optuna.create_study(direction="maximize", sampler=optuna.samplers.TPESampler(seed=seed))
    study.enqueue_trial(asdict(ClassicalParams()))
    if start is not None:
        study.enqueue_trial(asdict(start))
    study.optimize(objective, n_trials=n_trials)
    trials = [{"trial": t.number, "fruit_PQ": 100 * (t.value or 0.0), **t.params} for t in study.trials]
    return ClassicalParams(**study.best_params), trials


def read_params(
    path: str, voxel_size: float | None = None, key: str = ""
) -> tuple[ClassicalParams, float, int]:
    """``(params, voxel size, neighbours)`` of a JSON written by ``segment baseline-tune``.

    With ``voxel_size`` (the config's, named ``key``), parameters tuned at another voxel size
    are refused: the rules' thresholds are per voxel."""
    import json
    from pathlib import Path

    try:
        saved = json.loads(Path(path).read_text())
        params = ClassicalParams(**saved["params"])
        saved_voxel, neighbours = float(saved["voxel_size"]), int(saved["neighbours"])
    except FileNotFoundError as exc:
        raise input_error(path, "no such file") from exc
    except (ValueError, KeyError, TypeError) as exc:
        raise input_error(path, f"not a classical-baseline parameter file ({exc})") from exc
    if voxel_size is not None and not np.isclose(saved_voxel, voxel_size):
        raise input_error(
            path, f"tuned at voxel size {saved_voxel:g} m, but config {key} is {voxel_size:g} m"
        )
    return params, saved_voxel, neighbours
