"""Saliency feature operators. Each takes a *field* (the colour image, or later the motion field) so one
operator serves both the static and the motion version of a feature."""

from saltorch.features.contrast import MultiScaleContrast, multi_scale_contrast
from saltorch.features.utils import min_max_normalize

__all__ = ["MultiScaleContrast", "min_max_normalize", "multi_scale_contrast"]
