"""The classical baseline on a toy row: rules + DBSCAN find red fruit; Optuna tuning improves PQ."""

import numpy as np

from fruitpipe.geometry.voxel_grid import downsample, occupied_voxels
from fruitpipe.metrics.panoptic import panoptic_scores
from fruitpipe.segment.classical import ClassicalParams, segment_classical, tune, voxel_features


def toy_row(seed=0, n_fruit=10):
    """Brown ground, flat green leaves, and red fruit spheres touching nothing."""
    rng = np.random.default_rng(seed)
    ground = np.column_stack([rng.uniform(0, 0.8, 30000), rng.uniform(-0.1, 0.1, 30000), np.zeros(30000)])
    leaves = np.column_stack(
        [rng.uniform(0, 0.8, 10000), rng.uniform(-0.05, 0.05, 10000), np.full(10000, 0.25)]
    )
    parts, colours, inst = [ground, leaves], [(120, 90, 60)] * 30000 + [(60, 140, 50)] * 10000, []
    inst = [np.zeros(40000, np.uint32)]
    for k in range(n_fruit):
        v = rng.normal(size=(400, 3))
        r = rng.uniform(0.01, 0.015)
        parts.append(np.array([0.04 + 0.08 * k, 0.0, 0.1]) + r * v / np.linalg.norm(v, axis=1, keepdims=True))
        colours += [(200, 40, 40)] * 400
        inst.append(np.full(400, k + 1, np.uint32))
    rgb = np.clip(np.array(colours) + rng.normal(0, 8, (len(colours), 3)), 0, 255).astype(np.uint8)
    return np.concatenate(parts), rgb, np.concatenate(inst)


def test_voxel_helpers_agree_with_a_direct_computation():
    xyz = np.array([[0.001, 0.001, 0.001], [0.002, 0.0, 0.0], [0.011, 0.0, 0.0], [-0.001, 0, 0]])
    voxels, inverse = occupied_voxels(xyz, 0.01)
    assert voxels.tolist() == [[-1, 0, 0], [0, 0, 0], [1, 0, 0]]
    assert inverse.tolist() == [1, 1, 2, 0]
    centroids, _ = downsample(xyz, 0.01)
    assert np.allclose(centroids[1], [0.0015, 0.0005, 0.0005])


def test_rules_find_red_fruit_and_reject_planes():
    xyz, rgb, gt = toy_row()
    f = voxel_features(xyz, rgb, 0.004, 24)
    ground = f.centroid[:, 2] < 0.01
    fruit = np.bincount(f.inverse, gt > 0, len(f.centroid)) > 0
    assert np.median(f.variation[ground]) < np.median(f.variation[fruit])
    assert np.all(f.redness[fruit] > 0.2)
    instance, confidence = segment_classical(xyz, rgb, ClassicalParams(), 0.004, 24)
    scores = panoptic_scores(gt, instance)
    assert scores["fruit"].pq > 0.9 and scores["background"].iou > 0.99
    assert np.array_equal(confidence, (instance > 0).astype(np.float32))


def test_tuning_beats_a_poor_start():
    xyz, rgb, gt = toy_row(seed=1)
    f = voxel_features(xyz, rgb, 0.004, 24)
    poor = ClassicalParams(red_min=0.5, eps=0.003)  # no voxel is that red: nothing found
    from fruitpipe.segment.classical import segment_features

    assert panoptic_scores(gt, segment_features(f, poor))["fruit"].pq == 0.0
    best, trials = tune([(f, gt)], n_trials=12, seed=0)
    assert len(trials) == 12
    assert panoptic_scores(gt, segment_features(f, best))["fruit"].pq > 0.8
