"""The paper's constraints as closed forms: EPMC (the tool holds the distance band and points
at the MPOI, eq. 1), NSV (the camera sees the whole TROI, eq. 2, large enough, eq. 3) and
the body's occlusion of the view.

The modules are public (``reachmap.constraints.epmc``, ``.nsv``, ``.occlusion``); their
functions of the same name are reached through them (``epmc.epmc``, ``nsv.nsv``), so that the
module names are not shadowed here."""

from reachmap.constraints.epmc import epmc_margins, mtc
from reachmap.constraints.nsv import (
    area_ratio,
    coverage_margin,
    ground_to_image,
    homography,
    image_area,
    image_to_ground,
    pixel_count_area,
)
from reachmap.constraints.occlusion import view_blocked

__all__ = [
    "area_ratio",
    "coverage_margin",
    "epmc_margins",
    "ground_to_image",
    "homography",
    "image_area",
    "image_to_ground",
    "mtc",
    "pixel_count_area",
    "view_blocked",
]
