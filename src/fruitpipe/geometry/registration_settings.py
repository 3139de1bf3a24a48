"""The knobs of session registration (config section ``registration``).

Kept apart from the estimation code so the command line can show the defaults without
importing open3d, scipy and pandas (every ``fruitpipe`` call builds the whole parser).
"""

from __future__ import annotations

from dataclasses import dataclass

from fruitpipe.errors import FruitpipeError

COARSE_MODES = ("auto", "always", "never")
ICP_METHODS = ("point_to_plane", "colored")


@dataclass(frozen=True)
class RegistrationSettings:
    """Every knob of the estimate (config section ``registration``)."""

    voxel_size: float = 0.005  # finest ICP scale (m)
    coarse_voxel_size: float = 0.04  # FPFH + RANSAC scale, and the first ICP scale (m)
    fruit_clearance: float = 0.04  # static points are at least this far from fruit (m)
    coarse: str = "auto"  # auto: FPFH + RANSAC when ICP alone moves > coarse_voxel_size
    method: str = "point_to_plane"  # or "colored"
    max_correspondence: float = 0.01  # distance for the reported fitness / inlier RMSE (m)
    min_fitness: float = 0.8  # poorer registrations fail
    max_rmse: float = 0.006  # (m) poorer ones fail; includes ~0.8 voxel of sampling spacing
    ransac_iterations: int = 200000
    ransac_confidence: float = 0.9999
    icp_iterations: int = 60
    seed: int = 0

    def __post_init__(self) -> None:
        if self.coarse not in COARSE_MODES:
            raise FruitpipeError(
                f"registration: coarse must be one of {', '.join(COARSE_MODES)}, got {self.coarse!r}"
            )
        if self.method not in ICP_METHODS:
            raise FruitpipeError(
                f"registration: method must be one of {', '.join(ICP_METHODS)}, got {self.method!r}"
            )
        if not 0 < self.voxel_size <= self.coarse_voxel_size:
            raise FruitpipeError("registration: need 0 < voxel_size <= coarse_voxel_size")
