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
finest scale (by coloured ICP if asked). A level, a start's refinement or the result that
fits worse than its own input is dropped (ICP can run off on thin or degenerate
structure), so the estimate never fits worse than the pose as given. Scales left ``auto``
come from the scenes' point spacing and extent (:func:`resolve_scales`).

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
from dataclasses import asdict, dataclass, replace
from pathlib import Path

import numpy as np
import pandas as pd
from scipy.spatial import cKDTree

from fruitpipe.errors import FruitpipeError, input_error
from fruitpipe.geometry.registration_settings import AUTO, RegistrationSettings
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
    fitness: float  # of the result, at max_correspondence
    inlier_rmse: float
    identity_fitness: float  # of the session as given, at the same distance
    identity_inlier_rmse: float
    coarse_run: bool  # whether FPFH + RANSAC ran
    start: str  # "given" or "coarse": the start whose refinement won
    rejected_levels: int  # ICP levels not kept because they fit worse than their input
    source_points: int
    reference_points: int
    voxel_size: float  # the scales used (``auto`` ones as derived from the scene)
    coarse_voxel_size: float
    max_correspondence: float
    max_rmse: float

    def to_dict(self) -> dict:
        out = asdict(self)
        out["matrix"] = self.matrix.tolist()
        out["rotation_deg"] = rotation_angle_deg(self.matrix[:3, :3])
        out["translation_m"] = float(np.linalg.norm(self.matrix[:3, 3]))
        return out


@dataclass(frozen=True)
class Fit:
    """Share of the source voxels with a reference voxel within a distance, and their RMSE."""

    fitness: float
    inlier_rmse: float
    points: int  # source voxels the fitness is a share of

    def worse_than(self, other: Fit) -> bool:
        """Fitness decides, the RMSE breaks ties: the RMSE of a handful of inliers says
        nothing, so it may not veto a pose that brings more of the scene into reach."""
        if self.fitness != other.fitness:
            return self.fitness < other.fitness
        return self.inlier_rmse > other.inlier_rmse

    def clearly_worse_than(self, other: Fit) -> bool:
        """Worse by more than the figures resolve: a fitness lower by more than one standard
        error of a share, or one within it and an RMSE higher by more than 1/sqrt(inliers).

        A converged ICP step moves a pose by a fraction of a millimetre and flips a few
        voxels across the distance either way; a level that runs off loses far more.
        """
        share_error = max(np.sqrt(other.fitness * (1.0 - other.fitness) / other.points), 1.0 / other.points)
        if abs(self.fitness - other.fitness) > share_error:
            return self.fitness < other.fitness
        inliers = max(1.0, other.fitness * other.points)
        return self.inlier_rmse > other.inlier_rmse * (1.0 + 1.0 / np.sqrt(inliers))

    def __str__(self) -> str:
        return f"fitness {self.fitness:.3f}, RMSE {self.inlier_rmse:.5f} m"


def point_spacing(xyz: np.ndarray, sample: int = 20000) -> float:
    """Median distance from a point to its nearest distinct neighbour (on a strided sample)."""
    distance, _ = cKDTree(xyz).query(xyz[:: max(1, len(xyz) // sample)], k=2)
    distinct = distance[:, 1][distance[:, 1] > 0]
    return float(np.median(distinct)) if len(distinct) else 0.0


def thinnest_extent(xyz: np.ndarray, sample: int = 20000) -> float:
    """The scene's smallest 1st-99th percentile extent along its principal axes: a row's
    width or height, a seedling's size, whatever frame the scanner wrote it in."""
    points = xyz[:: max(1, len(xyz) // sample)]
    centred = points - points.mean(axis=0)
    _, _, axes = np.linalg.svd(centred, full_matrices=False)
    low, high = np.percentile(centred @ axes.T, [1, 99], axis=0)
    return float((high - low).min())


def resolve_scales(
    settings: RegistrationSettings, source_xyz: np.ndarray, reference_xyz: np.ndarray
) -> RegistrationSettings:
    """``settings`` with every ``auto`` scale derived from the two scenes.

    The coarse voxel is an eighth of the thinner scene's thinnest extent (features then
    span plant and gutter, not leaf texture), and at least 8 point spacings; the finest
    voxel is an eighth of the coarse one, and at least one spacing (a finer voxel holds
    no more than one point). The fruit clearance is the coarse voxel (what the coarsest
    features would see of a fruit), fitness is measured at 2 finest voxels and the RMSE
    bound is 1.2 voxels: on a strawberry row, the 4 cm / 5 mm / 4 cm / 1 cm / 6 mm tuned
    by hand.
    """
    if settings.resolved:
        return settings
    for label, xyz in (("source", source_xyz), ("reference", reference_xyz)):
        if len(xyz) < 10:
            raise FruitpipeError(f"registration: the {label} has only {len(xyz)} points; nothing to register")
    spacing = max(point_spacing(source_xyz), point_spacing(reference_xyz))
    thinnest = min(thinnest_extent(source_xyz), thinnest_extent(reference_xyz))
    coarse = settings.coarse_voxel_size
    if coarse == AUTO:
        coarse = _two_digits(max(thinnest / 8.0, 8.0 * spacing))
        if settings.voxel_size != AUTO:
            coarse = max(coarse, settings.voxel_size)
    voxel = settings.voxel_size
    if voxel == AUTO:
        voxel = min(_two_digits(max(coarse / 8.0, spacing)), coarse)
    if not voxel > 0:
        raise FruitpipeError(
            "registration: the scenes have no extent to derive scales from; give voxel_size and "
            "coarse_voxel_size in metres"
        )
    resolved = replace(
        settings,
        voxel_size=voxel,
        coarse_voxel_size=coarse,
        fruit_clearance=coarse if settings.fruit_clearance == AUTO else settings.fruit_clearance,
        max_correspondence=_auto_or(settings.max_correspondence, 2.0 * voxel),
        max_rmse=_auto_or(settings.max_rmse, 1.2 * voxel),
    )
    log.info(
        "registration: scales (point spacing %.2g m, thinnest extent %.2g m): voxel %.2g m, coarse "
        "voxel %.2g m, fruit clearance %.2g m, fitness at %.2g m, RMSE bound %.2g m",
        spacing,
        thinnest,
        resolved.voxel_size,
        resolved.coarse_voxel_size,
        resolved.fruit_clearance,
        resolved.max_correspondence,
        resolved.max_rmse,
    )
    return resolved


def _two_digits(value: float) -> float:
    """Two significant digits, so a derived scale reads well and does not follow noise."""
    return float(f"{value:.2g}")


def _auto_or(value: float | str, derived: float) -> float:
    return _two_digits(derived) if value == AUTO else value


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
    """Rigid transform taking ``source`` onto ``reference``, estimated on static structure.

    Every ICP level and every start's refinement is kept only when it fits no worse than
    its own input at the same distance (:meth:`Fit.clearly_worse_than`), and the result
    only when it fits no worse than the pose as given (:meth:`Fit.worse_than`).
    """
    import open3d as o3d

    o3d.utility.random.seed(settings.seed)
    o3d.utility.set_verbosity_level(o3d.utility.VerbosityLevel.Error)  # its warnings bypass our log
    settings = resolve_scales(settings, source.xyz, reference.xyz)
    src_static = source.subset(
        static_mask(source, settings.fruit_clearance, source_fruits, settings.voxel_size)
    )
    ref_static = reference.subset(
        static_mask(reference, settings.fruit_clearance, reference_fruits, settings.voxel_size)
    )
    # ICP linearises rotations about the origin: far from it (a scanner frame), a small
    # turn becomes a large shift and the solve can run off, so all runs about the scene.
    centre = ref_static.xyz.mean(axis=0) if len(ref_static) else np.zeros(3)
    scales = _scales(settings.voxel_size, settings.coarse_voxel_size)
    src_clouds = {s: _cloud(src_static, s, centre) for s in scales}
    ref_clouds = {s: _cloud(ref_static, s, centre) for s in scales}
    for label, clouds in (("source", src_clouds), ("reference", ref_clouds)):
        if len(clouds[scales[0]].points) < 10:
            raise FruitpipeError(
                f"registration: the {label} has only {len(clouds[scales[0]].points)} static "
                f"voxels at {scales[0]} m; nothing to register on"
            )

    def fit(matrix: np.ndarray, scale: float, distance: float) -> Fit:
        quality = o3d.pipelines.registration.evaluate_registration(
            src_clouds[scale], ref_clouds[scale], distance, matrix
        )
        return Fit(float(quality.fitness), float(quality.inlier_rmse), len(src_clouds[scale].points))

    rejected = 0

    def refined(matrix: np.ndarray, levels: list[float], colored: bool = False) -> np.ndarray:
        nonlocal rejected
        for scale in levels:
            before = fit(matrix, scale, 2.0 * scale)
            if before.fitness == 0.0:
                continue  # nothing within reach at this scale
            candidate = _refine(src_clouds[scale], ref_clouds[scale], scale, matrix, settings, colored)
            after = fit(candidate, scale, 2.0 * scale)
            log.debug("registration: ICP at %.4f m: %s -> %s", scale, before, after)
            if not after.clearly_worse_than(before):
                matrix = candidate
            else:
                rejected += 1
                log.info(
                    "registration: ICP at %.4f m %s (%s -> %s at %.4f m); not kept, the pose before goes on",
                    scale,
                    "diverged" if after.fitness < 0.5 * before.fitness else "fit worse",
                    before,
                    after,
                    2.0 * scale,
                )
        return matrix

    # Each start is refined down to the last-but-finest scale and compared there; only the
    # winner pays for the finest scale, which costs as much as all coarser ones together.
    probe = scales[:-1] or scales
    probe_distance = max(settings.max_correspondence, 2.0 * probe[-1])

    def probe_fit(matrix: np.ndarray) -> Fit:
        return fit(matrix, probe[-1], probe_distance)

    def refined_start(start: np.ndarray, name: str) -> np.ndarray:
        matrix = refined(start, probe)
        if not probe_fit(matrix).clearly_worse_than(probe_fit(start)):
            return matrix
        log.info(
            "registration: ICP from the %s start fit worse (%s) than the start (%s); the start carries on",
            name,
            probe_fit(matrix),
            probe_fit(start),
        )
        return start

    matrix, start, coarse_run = None, "coarse", settings.coarse == "always"
    if not coarse_run:
        matrix, start = refined_start(np.eye(4), "given"), "given"
        moved = _largest_displacement(matrix, np.asarray(src_clouds[scales[0]].points))
        fitness = probe_fit(matrix).fitness
        log.info("registration: ICP from the given pose moved it by %.3f m (fitness %.3f)", moved, fitness)
        # ICP is trusted for small corrections only; a large one may be a slide along the
        # row onto the wrong plant, so the feature-based start has to confirm or beat it.
        coarse_run = settings.coarse == "auto" and (
            moved > settings.coarse_voxel_size or fitness < settings.min_fitness
        )
    if coarse_run:
        coarse = _coarse_alignment(src_clouds[scales[0]], ref_clouds[scales[0]], scales[0], settings)
        candidate = refined_start(coarse, "coarse")
        if matrix is None or probe_fit(candidate).fitness > probe_fit(matrix).fitness:
            matrix, start = candidate, "coarse"
    if len(scales) > 1 or settings.method == "colored":
        matrix = refined(matrix, scales[-1:], colored=settings.method == "colored")

    finest = scales[-1]
    identity = fit(np.eye(4), finest, settings.max_correspondence)
    matrix = np.round(_conjugated(matrix, centre), MATRIX_DECIMALS)
    quality = fit(_conjugated(matrix, -centre), finest, settings.max_correspondence)
    if quality.worse_than(identity):
        log.info(
            "registration: the estimate (%s) fits worse than the pose as given (%s); keeping that",
            quality,
            identity,
        )
        matrix, quality, start = np.eye(4), identity, "given"
    return Registration(
        matrix=matrix,
        fitness=quality.fitness,
        inlier_rmse=quality.inlier_rmse,
        identity_fitness=identity.fitness,
        identity_inlier_rmse=identity.inlier_rmse,
        coarse_run=bool(coarse_run),
        start=start,
        rejected_levels=rejected,
        source_points=len(src_clouds[finest].points),
        reference_points=len(ref_clouds[finest].points),
        voxel_size=settings.voxel_size,
        coarse_voxel_size=settings.coarse_voxel_size,
        max_correspondence=settings.max_correspondence,
        max_rmse=settings.max_rmse,
    )


def _conjugated(matrix: np.ndarray, shift: np.ndarray) -> np.ndarray:
    """``matrix`` of the frame shifted by ``-shift``, written in the unshifted frame."""
    move = np.eye(4)
    move[:3, 3] = shift
    back = np.eye(4)
    back[:3, 3] = -shift
    return move @ matrix @ back


def _largest_displacement(matrix: np.ndarray, xyz: np.ndarray) -> float:
    """How far ``matrix`` moves the farthest point of ``xyz``'s bounding box (metres)."""
    return transform_error(matrix, np.eye(4), xyz)[0]


def check_quality(result: Registration, settings: RegistrationSettings, session: str, reference: str) -> None:
    """Fail loudly when the estimate is not good enough to match fruit on (the RMSE bound
    and the distance are the ones the estimate ran with, ``auto`` ones as derived)."""
    problems = []
    if result.fitness < settings.min_fitness:
        problems.append(f"fitness {result.fitness:.3f} < {settings.min_fitness:.3f}")
    if result.inlier_rmse > result.max_rmse:
        problems.append(f"inlier RMSE {result.inlier_rmse * 1000:.2f} mm > {result.max_rmse * 1000:.2f} mm")
    if problems:
        raise FruitpipeError(
            f"session {session}: registration onto {reference} is poor: {', '.join(problems)} "
            f"(at {result.max_correspondence * 1000:.1f} mm correspondence distance)"
        )


def _scales(finest: float, coarsest: float) -> list[float]:
    """Voxel sizes from coarse to fine, halving each time, ending exactly at ``finest``
    (a halving that would land within 1.5x of it goes straight there)."""
    scales = [coarsest]
    while scales[-1] / 2.0 > finest * 1.5:
        scales.append(scales[-1] / 2.0)
    if scales[-1] != finest:
        scales.append(finest)
    return scales


def _cloud(table: PointTable, voxel_size: float, centre: np.ndarray):
    """Voxel-averaged open3d cloud about ``centre``, with normals (point-to-plane and
    coloured ICP need them)."""
    import open3d as o3d

    cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(table.xyz - centre))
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
    loss = reg.TukeyLoss(k=voxel_size)
    if colored:
        estimation = reg.TransformationEstimationForColoredICP(kernel=loss)
        result = reg.registration_colored_icp(source, reference, distance, init, estimation, criteria)
    else:
        estimation = reg.TransformationEstimationPointToPlane(loss)
        result = reg.registration_icp(source, reference, distance, init, estimation, criteria)
    return np.asarray(result.transformation)
