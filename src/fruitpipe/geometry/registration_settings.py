"""The knobs of session registration (config section ``registration``; the defaults are the
config schema's, fruitpipe.settings.from_schema).

Kept apart from the estimation code so the knobs can be checked without importing open3d.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from fruitpipe.errors import FruitpipeError
from fruitpipe.settings import from_schema, section_defaults

COARSE_MODES = ("auto", "always", "never")
ICP_METHODS = ("point_to_plane", "colored")
AUTO = "auto"  # a scale derived from the scene (see fruitpipe.geometry.register.resolve_scales)
AUTO_SCALES = ("voxel_size", "coarse_voxel_size", "fruit_clearance", "max_correspondence", "max_rmse")


@dataclass(frozen=True)
@from_schema(
    lambda: {k: v for k, v in section_defaults("registration").items() if k not in ("reference", "transform")}
)
class RegistrationSettings:
    """Every knob of the estimate (config section ``registration`` but the workflow's
    ``reference`` and ``transform``, which the command takes per session)."""

    voxel_size: float | str  # finest ICP scale (m), or auto
    coarse_voxel_size: float | str  # FPFH + RANSAC scale, and the first ICP scale (m), or auto
    fruit_clearance: float | str  # static points are at least this far from fruit (m), or auto
    coarse: str  # auto: FPFH + RANSAC when ICP alone moves > coarse_voxel_size
    method: str  # point_to_plane or colored
    max_correspondence: float | str  # distance for the reported fitness / inlier RMSE (m), or auto
    min_fitness: float  # poorer registrations fail
    max_rmse: float | str  # (m) poorer ones fail; includes ~0.8 voxel of sampling spacing, or auto
    ransac_iterations: int
    ransac_confidence: float
    icp_iterations: int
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
        for name in AUTO_SCALES:
            value = getattr(self, name)
            if value == AUTO:
                continue
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
                raise FruitpipeError(
                    f"registration: {name} must be a length in metres or 'auto', got {value!r}"
                )
            bound = ">=" if name == "fruit_clearance" else ">"  # no clearance: every point is static
            if value < 0 or (value == 0 and bound == ">"):
                raise FruitpipeError(f"registration: {name} must be {bound} 0, got {value!r}")
        if AUTO not in (self.voxel_size, self.coarse_voxel_size) and self.voxel_size > self.coarse_voxel_size:
            raise FruitpipeError(
                f"registration: need voxel_size <= coarse_voxel_size, got {self.voxel_size} > "
                f"{self.coarse_voxel_size}"
            )

    @property
    def resolved(self) -> bool:
        """Whether no scale is left ``auto``."""
        return all(getattr(self, name) != AUTO for name in AUTO_SCALES)
