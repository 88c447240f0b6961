"""Multi-scale contrast, the local feature of [Liu07] (eq. 4 of PAPER.md), on any field.

    f_c(p) = sum_{l=1..L} sum_{p' in N(p)} || I_l(p) - I_l(p') ||^2

``I_l`` is level ``l`` of a Gaussian pyramid of the field (kornia's ``build_pyramid``), ``N(p)`` a square
window around ``p`` (side 3: the paper's 8-neighbourhood; side 9: [Liu07]'s window). Each level's map is
resized back to full size before the sum. The same operator takes the colour image (static feature) or the
dense motion field (eq. 7).
"""

from __future__ import annotations

import torch
import torch.nn.functional as F

from saltorch.saliency.features.utils import FeatureModule, check_field, min_max_normalize, shrink_to_side

__all__ = [
    "MultiScaleContrast",
    "gaussian_pyramid",
    "multi_scale_contrast",
    "neighborhood_contrast",
]

# pyramid levels stop before a side would drop under this: a 3x3 neighbourhood needs some pixels
_MIN_LEVEL_SIDE = 4
_BINOMIAL_5 = (1 / 16, 4 / 16, 6 / 16, 4 / 16, 1 / 16)


def _binomial_blur(field: torch.Tensor) -> torch.Tensor:
    """The 5x5 binomial blur with reflect borders, as two 1-D passes of five weighted slices each."""
    padded = F.pad(field, (2, 2, 2, 2), mode="reflect")
    height, width = field.shape[-2:]
    rows = sum(weight * padded[..., i : i + height, :] for i, weight in enumerate(_BINOMIAL_5))
    return sum(weight * rows[..., :, j : j + width] for j, weight in enumerate(_BINOMIAL_5))


def gaussian_pyramid(field: torch.Tensor, levels: int) -> list[torch.Tensor]:
    """The levels of kornia's Gaussian pyramid (``kornia.geometry.transform.build_pyramid``), the original
    first: each level blurred by the 5x5 binomial kernel (reflect borders) and resized bilinearly to
    ``floor(side / 2)``.

    The same numbers as kornia's (checked in the tests), with the separable kernel applied as two 1-D passes
    of shifted slices instead of one 5x5 convolution, which is several times faster on the CPU (figures:
    docs/feature_choices.md).

    Args:
        field: ``(B, C, H, W)``.
        levels: number of levels, the original included.

    Returns:
        ``levels`` tensors ``(B, C, H_l, W_l)``.
    """
    pyramid = [field]
    for _ in range(levels - 1):
        blurred = _binomial_blur(pyramid[-1])
        height, width = pyramid[-1].shape[-2:]
        pyramid.append(F.interpolate(blurred, size=(height // 2, width // 2), mode="bilinear", align_corners=False))
    return pyramid


def _window_sum(field: torch.Tensor, window: int) -> torch.Tensor:
    """Sum over each pixel's ``window x window`` neighbourhood of an already padded field (valid part):
    separable, as ``window`` shifted slices per axis (faster than a pooling kernel for small windows)."""
    height, width = field.shape[-2] - window + 1, field.shape[-1] - window + 1
    rows = sum(field[..., i : i + height, :] for i in range(window))
    return sum(rows[..., j : j + width] for j in range(window))


def neighborhood_contrast(field: torch.Tensor, window: int = 3) -> torch.Tensor:
    """Sum of squared differences between each pixel and every pixel of its ``window x window`` neighbourhood.

    Computed in O(1) per pixel from two box sums,
    ``sum_d ||I(p) - I(p+d)||^2 = n ||I(p)||^2 - 2 I(p) . S1(p) + S2(p)`` with ``S1``, ``S2`` the window sums
    of ``I`` and ``I^2`` and ``n = window^2``; borders are replicated.

    Args:
        field: ``(B, C, H, W)`` float.
        window: odd side of the square neighbourhood, >= 3.

    Returns:
        ``(B, 1, H, W)``, summed over channels, >= 0.
    """
    if window < 3 or window % 2 == 0:
        raise ValueError(f"window: expected an odd side >= 3, got {window}")
    radius = window // 2
    padded = F.pad(field, (radius, radius, radius, radius), mode="replicate")
    count = float(window * window)
    window_sum = _window_sum(padded, window)
    window_sum_sq = _window_sum(padded * padded, window)
    contrast = count * field * field - 2.0 * field * window_sum + window_sum_sq
    # the expansion can dip a rounding error below zero where the neighbourhood is flat
    return contrast.sum(dim=1, keepdim=True).clamp(min=0.0)


def multi_scale_contrast(
    field: torch.Tensor, levels: int = 6, window: int = 3, normalize: bool = True, working_side: int | None = None
) -> torch.Tensor:
    """Multi-scale contrast (eq. 4) of a field.

    Args:
        field: ``(B, C, H, W)`` float: an image (any colour space) or a motion field.
        levels: pyramid levels including the original ([Liu07]: 6); capped where a level would get a side
            under 4 pixels.
        window: odd side of the neighbourhood; 3 is the 8-neighbourhood of the paper.
        normalize: min-max normalise each frame's map to [0, 1] (PAPER.md's convention for feature maps).
        working_side: when the field's long side is larger, it is shrunk to this first (area average) and the
            map resized back bilinearly: the pyramid's first level is then the shrunk field. ``None``: full size.

    Returns:
        ``(B, 1, H, W)`` contrast map, same dtype and device as ``field``.

    Example:
        >>> image = torch.zeros(1, 3, 32, 32); image[..., 12:20, 12:20] = 1.0
        >>> contrast = multi_scale_contrast(image, levels=3)
        >>> contrast.shape, float(contrast[0, 0, 12, 12]) > float(contrast[0, 0, 0, 0])
        (torch.Size([1, 1, 32, 32]), True)
    """
    check_field(field)
    if levels < 1:
        raise ValueError(f"levels: expected >= 1, got {levels}")
    if working_side is not None and working_side < 1:
        raise ValueError(f"working_side: expected >= 1 or None, got {working_side}")
    height, width = field.shape[-2:]
    if working_side is not None and max(height, width) > working_side:
        small = shrink_to_side(field, working_side)
        shrunk = multi_scale_contrast(small, levels, window, normalize=False)
        total = F.interpolate(shrunk, size=(height, width), mode="bilinear", align_corners=False)
        return min_max_normalize(total) if normalize else total
    usable = 1
    while usable < levels and min(height, width) >> usable >= _MIN_LEVEL_SIDE:
        usable += 1
    pyramid = gaussian_pyramid(field, usable)
    total = neighborhood_contrast(pyramid[0], window)
    for level in pyramid[1:]:
        level_map = neighborhood_contrast(level, window)
        total = total + F.interpolate(level_map, size=(height, width), mode="bilinear", align_corners=False)
    return min_max_normalize(total) if normalize else total


class MultiScaleContrast(FeatureModule):
    """Module form of :func:`multi_scale_contrast`: ``(B, C, H, W) -> (B, 1, H, W)``; its keyword
    settings and defaults are the function's."""

    function = staticmethod(multi_scale_contrast)
