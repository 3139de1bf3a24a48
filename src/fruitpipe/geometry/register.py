"""Rigid registration of a session onto the row's reference frame.

Weekly scans leave the scanner in its own frame each time, and fruit matching with a 5 cm
gate only means something when sessions agree to a few millimetres. The estimate uses the
*static* structure only (gutter, substrate, floor, plants: points farther than a clearance
from annotated fruit points and from the spheres of given fruit tables), because fruit
grow and move between weeks. Point-to-plane ICP with a robust kernel runs coarse to fine
from the given pose; when it has to move the pose by more than the coarse voxel (or ends
poor), the initial misalignment was large, and ICP may have slid a plant onto its
neighbour along the row, which looks as good as the right answer to ICP but not to
feature matching. Then a coarse alignment from FPFH features + RANSAC is refined the same
way and the start with the better fitness wins; the winner alone is refined at the
finest scale (by coloured ICP if asked).

Transform files (the sheet's ``transform`` column) map scanner coordinates onto the row
frame, ``p_row = M @ [p_scanner, 1]``, and may be:

- whitespace text: 4 lines of 4 numbers (``#`` starts a comment), any extension;
- ``.npy``: a (4, 4) float array;
- ``.json``: ``[[...], [...], [...], [...]]`` or an object with a ``"matrix"`` key (so a
  ``results/registration/{session}.json`` report can be re-used as a fixed transform).

The matrix must be rigid: orthonormal rotation with determinant +1 and last row
``0 0 0 1``.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import pandas as pd
from scipy.spatial import cKDTree

from fruitpipe.errors import FruitpipeError, input_error
from fruitpipe.geometry.registration_settings import RegistrationSettings
from fruitpipe.io.points import PointTable, metadata_json
from fruitpipe.log import log

RIGID_TOLERANCE = 1e-5
MATRIX_DECIMALS = 12  # ICP's threaded sums differ in the last bit between runs; reports must not


# ---------------------------------------------------------------- transform files


def read_transform(path: str | Path) -> np.ndarray:
    """Read a rigid 4x4 matrix from text, ``.npy`` or ``.json``; bad files are user errors."""
    path = Path(path)
    if not path.is_file():
        raise input_error(path, "no such transform file")
    suffix = path.suffix.lower()
    try:
        if suffix == ".npy":
            matrix = np.load(path, allow_pickle=False)
        elif suffix == ".json":
            data = json.loads(path.read_text())
            matrix = data.get("matrix") if isinstance(data, dict) else data
            if matrix is None:
                raise input_error(path, 'JSON transform needs a 4x4 list or a "matrix" key')
            matrix = np.asarray(matrix, dtype=np.float64)
        else:
            matrix = np.loadtxt(path, dtype=np.float64, comments="#", ndmin=2)
    except FruitpipeError:
        raise
    except (ValueError, TypeError, OSError, UnicodeDecodeError) as exc:
        problem = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise input_error(path, f"not a readable 4x4 transform ({problem})") from exc
    return check_rigid(np.asarray(matrix), path)


def check_rigid(matrix: np.ndarray, source: object) -> np.ndarray:
    """Return ``matrix`` as float64 when it is a finite rigid 4x4 transform, else raise."""
    if matrix.shape != (4, 4):
        raise input_error(source, f"transform must be 4x4, got shape {tuple(matrix.shape)}")
    if not np.issubdtype(matrix.dtype, np.number):
        raise input_error(source, f"transform must be numeric, got {matrix.dtype}")
    matrix = matrix.astype(np.float64)
    if not np.isfinite(matrix).all():
        raise input_error(source, "transform has non-finite entries")
    if not np.allclose(matrix[3], [0.0, 0.0, 0.0, 1.0], atol=RIGID_TOLERANCE):
        raise input_error(source, f"transform's last row must be 0 0 0 1, got {matrix[3].tolist()}")
    rotation = matrix[:3, :3]
    orthonormal_error = float(np.abs(rotation @ rotation.T - np.eye(3)).max())
    if orthonormal_error > RIGID_TOLERANCE or np.linalg.det(rotation) <= 0:
        raise input_error(
            source,
            "transform is not rigid (rotation part not orthonormal with "
            f"determinant +1; max |R R^T - I| = {orthonormal_error:.2g})",
        )
    return matrix


def apply_transform(table: PointTable, matrix: np.ndarray) -> PointTable:
    """Move the points by ``matrix``; the metadata keeps the total transform applied so far."""
    previous = (
        np.asarray(json.loads(table.metadata["transform"])) if "transform" in table.metadata else np.eye(4)
    )
    total = matrix @ previous
    xyz = table.xyz @ matrix[:3, :3].T + matrix[:3, 3]
    metadata = dict(table.metadata, transform=metadata_json(total.tolist()))
    return PointTable(np.ascontiguousarray(xyz), table.rgb, table.intensity, table.instance, metadata)


def transform_error(estimated: np.ndarray, truth: np.ndarray, xyz: np.ndarray) -> tuple[float, float]:
    """(largest point displacement in metres over ``xyz``'s bounding box, rotation error in degrees).

    The displacement between two rigid maps is largest at a corner of any box holding the
    points, so this bounds the error of every point of the scene, not only at the origin.
    """
    delta = estimated @ np.linalg.inv(truth)
    lo, hi = xyz.min(axis=0), xyz.max(axis=0)
    corners = np.array(
        [[hi[0] if i & 1 else lo[0], hi[1] if i & 2 else lo[1], hi[2] if i & 4 else lo[2]] for i in range(8)]
    )
    moved = truth[:3, :3] @ corners.T + truth[:3, 3:4]  # corners in the estimate's target frame
    displaced = delta[:3, :3] @ moved + delta[:3, 3:4]
    displacement = float(np.linalg.norm(displaced - moved, axis=0).max())
    return displacement, rotation_angle_deg(delta[:3, :3])


def rotation_angle_deg(rotation: np.ndarray) -> float:
    """Angle of a rotation matrix, in degrees."""
    cosine = (np.trace(rotation) - 1.0) / 2.0
    return float(np.degrees(np.arccos(np.clip(cosine, -1.0, 1.0))))


# ---------------------------------------------------------------- estimation


@dataclass
class Registration:
    """The estimate of one session onto its reference, as written to the report JSON."""

    matrix: np.ndarray
    fitness: float
    inlier_rmse: float
    coarse_run: bool  # whether FPFH + RANSAC ran
    start: str  # "given" or "coarse": the start whose refinement won
    source_points: int
    reference_points: int

    def to_dict(self) -> dict:
        out = asdict(self)
        out["matrix"] = self.matrix.tolist()
        out["rotation_deg"] = rotation_angle_deg(self.matrix[:3, :3])
        out["translation_m"] = float(np.linalg.norm(self.matrix[:3, 3]))
        return out


def static_mask(
    table: PointTable, clearance: float, fruits: list[pd.DataFrame] = (), voxel_size: float | None = None
) -> np.ndarray:
    """True for points farther than ``clearance`` from annotated fruit points and from the
    spheres (centre, radius) of the given fruit tables: the structure that does not move."""
    keep = np.ones(len(table), dtype=bool)
    if table.instance is not None and (table.instance > 0).any():
        fruit_xyz = table.xyz[table.instance > 0]
        if voxel_size:  # one point per fruit voxel is enough to measure clearance
            _, first = np.unique(np.floor(fruit_xyz / voxel_size).astype(np.int64), axis=0, return_index=True)
            fruit_xyz = fruit_xyz[first]
        distance, _ = cKDTree(fruit_xyz).query(table.xyz, distance_upper_bound=clearance)
        keep &= ~np.isfinite(distance)
    spheres = [frame for frame in fruits if len(frame)]
    if spheres:
        centres = np.concatenate([frame[["x", "y", "z"]].to_numpy(np.float64) for frame in spheres])
        reach = np.concatenate([frame["radius"].to_numpy(np.float64) for frame in spheres]) + clearance
        for inside in cKDTree(table.xyz).query_ball_point(centres, reach):
            keep[inside] = False
    return keep


def estimate_transform(
    source: PointTable,
    reference: PointTable,
    settings: RegistrationSettings,
    source_fruits: list[pd.DataFrame] = (),
    reference_fruits: list[pd.DataFrame] = (),
) -> Registration:
    """Rigid transform taking ``source`` onto ``reference``, estimated on static structure."""
    import open3d as o3d

    o3d.utility.random.seed(settings.seed)
    o3d.utility.set_verbosity_level(o3d.utility.VerbosityLevel.Error)  # its warnings bypass our log
    reg = o3d.pipelines.registration
    src_static = source.subset(
        static_mask(source, settings.fruit_clearance, source_fruits, settings.voxel_size)
    )
    ref_static = reference.subset(
        static_mask(reference, settings.fruit_clearance, reference_fruits, settings.voxel_size)
    )
    scales = _scales(settings.voxel_size, settings.coarse_voxel_size)
    src_clouds = {s: _cloud(src_static, s) for s in scales}
    ref_clouds = {s: _cloud(ref_static, s) for s in scales}
    for label, clouds in (("source", src_clouds), ("reference", ref_clouds)):
        if len(clouds[scales[0]].points) < 10:
            raise FruitpipeError(
                f"registration: the {label} has only {len(clouds[scales[0]].points)} static "
                f"voxels at {scales[0]} m; nothing to register on"
            )

    coarse_src, coarse_ref = src_clouds[scales[0]], ref_clouds[scales[0]]
    finest_src, finest_ref = src_clouds[scales[-1]], ref_clouds[scales[-1]]
    # Each start is refined down to the last-but-finest scale and compared there; only the
    # winner pays for the finest scale, which costs as much as all coarser ones together.
    probe = scales[:-1] or scales
    probe_distance = max(settings.max_correspondence, 2.0 * probe[-1])

    def refined(matrix: np.ndarray, levels: list[float], colored: bool = False) -> np.ndarray:
        for scale in levels:
            matrix = _refine(src_clouds[scale], ref_clouds[scale], scale, matrix, settings, colored)
        return matrix

    def probe_fitness(matrix: np.ndarray) -> float:
        return reg.evaluate_registration(
            src_clouds[probe[-1]], ref_clouds[probe[-1]], probe_distance, matrix
        ).fitness

    matrix, start, coarse_run = None, "coarse", settings.coarse == "always"
    if not coarse_run:
        matrix, start = refined(np.eye(4), probe), "given"
        moved = _largest_displacement(matrix, np.asarray(coarse_src.points))
        fitness = probe_fitness(matrix)
        log.info("registration: ICP from the given pose moved it by %.3f m (fitness %.3f)", moved, fitness)
        # ICP is trusted for small corrections only; a large one may be a slide along the
        # row onto the wrong plant, so the feature-based start has to confirm or beat it.
        coarse_run = settings.coarse == "auto" and (
            moved > settings.coarse_voxel_size or fitness < settings.min_fitness
        )
    if coarse_run:
        candidate = refined(_coarse_alignment(coarse_src, coarse_ref, scales[0], settings), probe)
        if matrix is None or probe_fitness(candidate) > probe_fitness(matrix):
            matrix, start = candidate, "coarse"
    if len(scales) > 1 or settings.method == "colored":
        matrix = refined(matrix, scales[-1:], colored=settings.method == "colored")
    matrix = np.round(matrix, MATRIX_DECIMALS)
    quality = reg.evaluate_registration(finest_src, finest_ref, settings.max_correspondence, matrix)
    return Registration(
        matrix=matrix,
        fitness=float(quality.fitness),
        inlier_rmse=float(quality.inlier_rmse),
        coarse_run=bool(coarse_run),
        start=start,
        source_points=len(finest_src.points),
        reference_points=len(finest_ref.points),
    )


def _largest_displacement(matrix: np.ndarray, xyz: np.ndarray) -> float:
    """How far ``matrix`` moves the farthest point of ``xyz``'s bounding box (metres)."""
    return transform_error(matrix, np.eye(4), xyz)[0]


def check_quality(result: Registration, settings: RegistrationSettings, session: str, reference: str) -> None:
    """Fail loudly when the estimate is not good enough to match fruit on."""
    problems = []
    if result.fitness < settings.min_fitness:
        problems.append(f"fitness {result.fitness:.3f} < {settings.min_fitness:.3f}")
    if result.inlier_rmse > settings.max_rmse:
        problems.append(f"inlier RMSE {result.inlier_rmse * 1000:.2f} mm > {settings.max_rmse * 1000:.2f} mm")
    if problems:
        raise FruitpipeError(
            f"session {session}: registration onto {reference} is poor: {', '.join(problems)} "
            f"(at {settings.max_correspondence * 1000:.1f} mm correspondence distance)"
        )


def _scales(finest: float, coarsest: float) -> list[float]:
    """Voxel sizes from coarse to fine, halving each time, ending exactly at ``finest``."""
    scales = [coarsest]
    while scales[-1] / 2.0 > finest * 1.0001:
        scales.append(scales[-1] / 2.0)
    if scales[-1] != finest:
        scales.append(finest)
    return scales


def _cloud(table: PointTable, voxel_size: float):
    """Voxel-averaged open3d cloud with normals (point-to-plane and coloured ICP need them)."""
    import open3d as o3d

    cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(table.xyz))
    cloud.colors = o3d.utility.Vector3dVector(table.rgb.astype(np.float64) / 255.0)
    cloud = cloud.voxel_down_sample(voxel_size)
    cloud.estimate_normals(o3d.geometry.KDTreeSearchParamHybrid(radius=2.5 * voxel_size, max_nn=30))
    return cloud


def _coarse_alignment(source, reference, voxel_size: float, settings: RegistrationSettings) -> np.ndarray:
    """FPFH feature matching + RANSAC: needs no initial guess."""
    import open3d as o3d

    reg = o3d.pipelines.registration
    search = o3d.geometry.KDTreeSearchParamHybrid(radius=5.0 * voxel_size, max_nn=100)
    src_features = reg.compute_fpfh_feature(source, search)
    ref_features = reg.compute_fpfh_feature(reference, search)
    distance = 1.5 * voxel_size
    result = reg.registration_ransac_based_on_feature_matching(
        source,
        reference,
        src_features,
        ref_features,
        True,
        distance,
        reg.TransformationEstimationPointToPoint(False),
        3,
        [reg.CorrespondenceCheckerBasedOnEdgeLength(0.9), reg.CorrespondenceCheckerBasedOnDistance(distance)],
        reg.RANSACConvergenceCriteria(settings.ransac_iterations, settings.ransac_confidence),
    )
    log.info("registration: RANSAC fitness %.3f at %.3f m", result.fitness, distance)
    return np.asarray(result.transformation)


def _refine(
    source, reference, voxel_size: float, init: np.ndarray, settings: RegistrationSettings, colored: bool
) -> np.ndarray:
    """One ICP level; the Tukey kernel down-weights what changed between weeks.

    Coloured ICP only polishes a converged pose (it loses its correspondences from far
    off), so the coarser levels are always point-to-plane.
    """
    import open3d as o3d

    reg = o3d.pipelines.registration
    distance = 2.0 * voxel_size
    criteria = reg.ICPConvergenceCriteria(1e-6, 1e-6, settings.icp_iterations)
    if reg.evaluate_registration(source, reference, distance, init).fitness == 0.0:
        return init  # nothing within reach at this scale
    loss = reg.TukeyLoss(k=voxel_size)
    if colored:
        estimation = reg.TransformationEstimationForColoredICP(kernel=loss)
        result = reg.registration_colored_icp(source, reference, distance, init, estimation, criteria)
    else:
        estimation = reg.TransformationEstimationPointToPlane(loss)
        result = reg.registration_icp(source, reference, distance, init, estimation, criteria)
    log.debug(
        "registration: ICP at %.4f m: fitness %.3f, RMSE %.5f m",
        voxel_size,
        result.fitness,
        result.inlier_rmse,
    )
    return np.asarray(result.transformation)
