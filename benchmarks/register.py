"""Registration: seconds per session against points, with open3d's plain pipeline as the floor.

    nice -n 10 python benchmarks/register.py [--steps 0.3 0.16 0.11] [--repeats 1] [--threads 2]

For each scanner angular step (the density knob; smaller = more points) a two-session demo
row is generated, misaligned by up to 0.5 m and 20 degrees (without the generator's
per-position scanner errors, so the errors are the registration's), and the second session is
registered onto the first, best of R runs each, the two alternating:

- ours:  ``fruitpipe.geometry.register.estimate_transform`` (static-structure mask, ICP from
         the given pose, FPFH + RANSAC when that moved too far, coarse-to-fine
         point-to-plane ICP with a Tukey kernel, winner refined at the finest scale);
- floor: open3d's plain global + local pipeline as its tutorial writes it (on the scales
         ours derived, ``auto`` by default): voxel
         down-sampling at the coarse voxel, normals, FPFH, RANSAC, then one point-to-plane
         ICP at the finest voxel, on all points (no mask, no second start).

Both start from NumPy arrays (cloud construction is timed). Prints points per session,
seconds for both, the ratio ours/floor, and each one's error against the generator's truth
(largest displacement over the scene in mm, rotation in degrees).
"""

from __future__ import annotations

import argparse
import logging
import os
import time

import numpy as np

from fruitpipe.geometry.register import (
    RegistrationSettings,
    estimate_transform,
    resolve_scales,
    transform_error,
)
from fruitpipe.io.points import PointTable
from fruitpipe.synth.params import make_params
from fruitpipe.synth.season import generate_season

# Without the generator's per-position scanner errors, which no rigid transform can undo,
# the errors below are those of the registration alone.
EXACT_POSITIONS = {"position_error_m": 0.0, "position_error_deg": 0.0}


def plain_open3d(source: PointTable, reference: PointTable, settings: RegistrationSettings) -> np.ndarray:
    """open3d's tutorial pipeline: FPFH + RANSAC at one voxel, one point-to-plane ICP at another."""
    import open3d as o3d

    reg = o3d.pipelines.registration
    o3d.utility.random.seed(settings.seed)

    def prepared(table: PointTable, voxel: float):
        cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(table.xyz)).voxel_down_sample(voxel)
        cloud.estimate_normals(o3d.geometry.KDTreeSearchParamHybrid(radius=2 * voxel, max_nn=30))
        return cloud

    coarse = settings.coarse_voxel_size
    src, ref = prepared(source, coarse), prepared(reference, coarse)
    search = o3d.geometry.KDTreeSearchParamHybrid(radius=5 * coarse, max_nn=100)
    src_fpfh, ref_fpfh = reg.compute_fpfh_feature(src, search), reg.compute_fpfh_feature(ref, search)
    distance = 1.5 * coarse
    ransac = reg.registration_ransac_based_on_feature_matching(
        src,
        ref,
        src_fpfh,
        ref_fpfh,
        True,
        distance,
        reg.TransformationEstimationPointToPoint(False),
        3,
        [reg.CorrespondenceCheckerBasedOnEdgeLength(0.9), reg.CorrespondenceCheckerBasedOnDistance(distance)],
        reg.RANSACConvergenceCriteria(settings.ransac_iterations, settings.ransac_confidence),
    )
    fine = settings.voxel_size
    src_fine, ref_fine = prepared(source, fine), prepared(reference, fine)
    icp = reg.registration_icp(
        src_fine,
        ref_fine,
        0.4 * coarse,
        ransac.transformation,
        reg.TransformationEstimationPointToPlane(),
        reg.ICPConvergenceCriteria(max_iteration=settings.icp_iterations),
    )
    return np.asarray(icp.transformation)


def timed_run(run) -> tuple[float, np.ndarray]:
    start = time.perf_counter()
    matrix = run()
    return time.perf_counter() - start, matrix


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--steps",
        type=float,
        nargs="+",
        default=[0.3, 0.16, 0.11],
        help="scanner angular steps in degrees (smaller = denser)",
    )
    parser.add_argument("--repeats", type=int, default=1)
    parser.add_argument("--threads", type=int, default=2, help="OpenMP threads for open3d")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    os.environ["OMP_NUM_THREADS"] = str(args.threads)  # read when open3d first starts its pool
    logging.getLogger("fruitpipe").setLevel(logging.WARNING)
    settings = RegistrationSettings(seed=args.seed)
    import open3d  # noqa: F401  (loaded once here, not inside the first timing)

    print(
        f"{'step':>5} {'points':>9} {'ours s':>7} {'floor s':>8} {'ratio':>6}  "
        f"{'ours err mm/deg':>16}  {'floor err mm/deg':>16}"
    )
    for step in args.steps:
        params = make_params(
            "demo",
            {
                "n_sessions": 2,
                "angular_step_deg": step,
                "misalign_translation_m": 0.5,
                "misalign_rotation_deg": 20.0,
                **EXACT_POSITIONS,
            },
        )
        first, second = generate_season(params, seed=args.seed).sessions
        reference, source = first.points(), second.points()
        truth = np.linalg.inv(first.to_row) @ second.to_row
        scales = resolve_scales(settings, source.xyz, reference.xyz)  # the floor gets the same voxels
        ours_s = floor_s = float("inf")
        for _ in range(args.repeats):  # alternate, so a busy spell hurts both alike
            seconds, ours = timed_run(lambda: estimate_transform(source, reference, settings).matrix)
            ours_s = min(ours_s, seconds)
            seconds, floor = timed_run(lambda: plain_open3d(source, reference, scales))
            floor_s = min(floor_s, seconds)
        ours_err = transform_error(ours, truth, reference.xyz)
        floor_err = transform_error(floor, truth, reference.xyz)
        print(
            f"{step:5.2f} {len(source):9d} {ours_s:7.2f} {floor_s:8.2f} {ours_s / floor_s:6.2f}  "
            f"{ours_err[0] * 1000:8.3f}/{ours_err[1]:7.4f}  {floor_err[0] * 1000:8.3f}/{floor_err[1]:7.4f}",
            flush=True,
        )


if __name__ == "__main__":
    main()
