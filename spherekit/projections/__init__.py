"""Projections on the same core: every image format maps pixels to rays and back.

[`ERP`][spherekit.projections.erp.ERP], [`Perspective`][spherekit.projections.perspective.Perspective],
[`Cubemap`][spherekit.projections.cubemap.Cubemap] and [`TangentImages`][spherekit.projections.tangent.TangentImages]
implement the [`Projection`][spherekit.projections.base.Projection] interface;
[`resample`][spherekit.projections.antialias.resample] converts images
between any two of them, [`resample_flow`][spherekit.projections.flow.resample_flow] converts flows.
"""

from ._plan import PLAN_CACHE
from .antialias import antialias_factor, resample, resample_antialiased
from .any_to_any import projection_grid
from .base import Projection
from .convenience import cubemap_to_erp, erp_to_cubemap, erp_to_perspective, perspective_to_erp
from .cubemap import (
    CUBE_FACES,
    CUBE_LAYOUTS,
    FACE_ROTATIONS,
    PY360_LAYOUTS,
    Cubemap,
    faces_from_layout,
    faces_to_layout,
)
from .erp import ERP
from .flow import (
    cubemap_flow_to_erp,
    erp_flow_to_cubemap,
    erp_flow_to_perspective,
    erp_flow_to_tiles,
    perspective_flow_to_erp,
    resample_flow,
    tiles_flow_to_erp,
)
from .perspective import CV_TO_CAMERA, Perspective, view_rotation
from .tangent import TangentImages, coverage_fov_deg, fibonacci_centers, icosahedron_centers, tangent_rotation

__all__ = [
    "Projection", "ERP", "Perspective", "Cubemap", "TangentImages",
    "projection_grid", "resample", "resample_antialiased", "antialias_factor", "PLAN_CACHE",
    "erp_to_cubemap", "cubemap_to_erp", "erp_to_perspective", "perspective_to_erp",
    "faces_to_layout", "faces_from_layout", "CUBE_FACES", "CUBE_LAYOUTS", "FACE_ROTATIONS", "PY360_LAYOUTS",
    "view_rotation", "CV_TO_CAMERA",
    "icosahedron_centers", "fibonacci_centers", "tangent_rotation", "coverage_fov_deg",
    "resample_flow", "erp_flow_to_perspective", "perspective_flow_to_erp", "erp_flow_to_cubemap",
    "cubemap_flow_to_erp", "erp_flow_to_tiles", "tiles_flow_to_erp",
]
