"""Saliency feature operators. Each takes a *field* (the colour image, or the dense motion field), so one
operator serves both the static and the motion version of a feature."""

from saltorch.saliency.features.color import to_color_space
from saltorch.saliency.features.contrast import MultiScaleContrast, multi_scale_contrast, neighborhood_contrast
from saltorch.saliency.features.distribution import (
    ColorSpatialDistribution,
    GmmSpatialDistribution,
    color_spatial_distribution,
    gmm_spatial_distribution,
)
from saltorch.saliency.features.flow import (
    motion_field,
    pyramidal_lucas_kanade,
    shi_tomasi_points,
    splat_flow,
    track_points,
)
from saltorch.saliency.features.histogram import CenterSurroundHistogram, center_surround_histogram, integral_histogram
from saltorch.saliency.features.integral import box_sum, integral_image
from saltorch.saliency.features.segmentation import graph_segmentation, segment_mean_colors
from saltorch.saliency.features.utils import min_max_normalize

__all__ = [
    "CenterSurroundHistogram",
    "ColorSpatialDistribution",
    "GmmSpatialDistribution",
    "MultiScaleContrast",
    "box_sum",
    "center_surround_histogram",
    "color_spatial_distribution",
    "gmm_spatial_distribution",
    "graph_segmentation",
    "integral_histogram",
    "integral_image",
    "min_max_normalize",
    "motion_field",
    "multi_scale_contrast",
    "neighborhood_contrast",
    "pyramidal_lucas_kanade",
    "segment_mean_colors",
    "shi_tomasi_points",
    "splat_flow",
    "to_color_space",
    "track_points",
]
