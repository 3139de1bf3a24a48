"""Tiling and stitching: an oracle segmenter must give every ground-truth fruit exactly once."""

import numpy as np
import pytest

from fruitpipe.geometry.tiles import make_tiles, relabel_consecutive, row_axis, stitch

WIDTH, OVERLAP, MARGIN = 0.3, 0.1, 0.004


def sphere(rng, centre, radius, n):
    v = rng.normal(size=(n, 3))
    return centre + radius * v / np.linalg.norm(v, axis=1, keepdims=True)


def row_scene(seed=0, length=1.5):
    """A ground plane along x plus fruit spheres, many of them on seams and at both ends."""
    rng = np.random.default_rng(seed)
    ground = np.column_stack([rng.uniform(0, length, 20000), rng.uniform(-0.1, 0.1, 20000), np.zeros(20000)])
    tiles = make_tiles(ground[:, 0], WIDTH, OVERLAP)
    # Put fruit exactly on every cut edge, core boundary and both row ends, plus random ones.
    special = [t.start for t in tiles] + [t.end for t in tiles] + [t.core_end for t in tiles[:-1]]
    xs = np.concatenate([special, rng.uniform(0, length, 20)])
    pts, inst = [ground], [np.zeros(len(ground), np.uint32)]
    for k, x in enumerate(xs):
        r = rng.uniform(0.005, OVERLAP / 2 - MARGIN - 0.001)
        pts.append(sphere(rng, np.array([x, 0.4 * (k % 2) - 0.2 + 0.6 * k, 0.1]), r, 300))
        inst.append(np.full(300, 1000 + 7 * k, np.uint32))
    return np.concatenate(pts), np.concatenate(inst)


def oracle_stitch(xyz, gt, seed=1):
    rng = np.random.default_rng(seed)
    u = xyz[:, row_axis(xyz)]
    tiles = make_tiles(u, WIDTH, OVERLAP)
    instances, scores = [], []
    for tile in tiles:
        local = gt[tile.points]
        perm = rng.permutation(int(gt.max()) + 1).astype(np.uint32) + 1
        instances.append(np.where(local > 0, perm[local], 0))  # arbitrary per-tile ids
        scores.append((local > 0).astype(np.float32))
    return stitch(u, tiles, instances, scores, MARGIN), tiles


def test_tiles_cover_the_row_and_cores_partition_it():
    u = np.random.default_rng(0).uniform(-0.2, 1.93, 5000)
    tiles = make_tiles(u, WIDTH, OVERLAP)
    assert tiles[0].start == pytest.approx(u.min()) and tiles[-1].end == pytest.approx(u.max())
    covered = np.zeros(len(u), int)
    in_core = np.zeros(len(u), int)
    for a, b in zip(tiles[:-1], tiles[1:]):
        assert a.end - b.start >= OVERLAP - 1e-12
    for t in tiles:
        covered[t.points] += 1
        in_core += (u >= t.core_start) & (u < t.core_end)
        assert np.all((u[t.points] >= t.start) & (u[t.points] <= t.end + 1e-12))
    assert covered.min() >= 1 and np.all(in_core == 1)
    assert not tiles[0].cut_start and not tiles[-1].cut_end


def test_short_row_is_one_tile():
    tiles = make_tiles(np.array([0.0, 0.1, 0.2]), WIDTH, OVERLAP)
    assert len(tiles) == 1 and len(tiles[0].points) == 3


def test_oracle_segmenter_gives_every_fruit_exactly_once():
    xyz, gt = row_scene()
    (instance, score), tiles = oracle_stitch(xyz, gt)
    assert len(tiles) >= 5
    # Exactly the same partition of the points: a bijection between GT and predicted ids.
    pairs = np.unique(np.stack([gt, instance]), axis=1)
    assert len(np.unique(gt)) == len(np.unique(instance)) == pairs.shape[1]
    assert np.all((gt > 0) == (instance > 0))
    assert np.array_equal(score, (gt > 0).astype(np.float32))


def test_an_oversized_fruit_is_never_duplicated():
    # A fruit larger than the overlap allows is partial in both tiles: it may be lost, never doubled.
    rng = np.random.default_rng(3)
    xyz, gt = row_scene()
    tiles = make_tiles(xyz[:, 0], WIDTH, OVERLAP)
    big = sphere(rng, np.array([tiles[0].core_end, 0.0, 0.3]), 0.2, 2000)
    xyz2 = np.concatenate([xyz, big])
    gt2 = np.concatenate([gt, np.full(2000, 5, np.uint32)])
    (instance, _), _ = oracle_stitch(xyz2, gt2)
    assert len(np.unique(instance[-2000:])) == 1


def test_relabel_consecutive():
    assert relabel_consecutive(np.array([0, 5, 5, 9, 0], np.uint32)).tolist() == [0, 1, 1, 2, 0]
    assert relabel_consecutive(np.array([3, 3, 8], np.uint32)).tolist() == [1, 1, 2]
