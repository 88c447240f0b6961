"""Colour spaces the static features can work in."""

from __future__ import annotations

import torch
from kornia.color import rgb_to_lab

__all__ = [
    "COLOR_SPACES",
    "to_color_space",
]

COLOR_SPACES = ("rgb", "lab")


def to_color_space(image: torch.Tensor, space: str) -> torch.Tensor:
    """Convert ``(B, 3, H, W)`` RGB in [0, 1] to ``space``.

    Lab is scaled by 1/100 (L in [0, 1], a and b about [-1.3, 1.3]) so that squared differences are of the
    same order as in RGB and one set of gains serves both.

    Example: white is L = 1 with a = b = 0; pure red is L 0.53, a 0.80, b 0.67.
        >>> white_and_red = torch.tensor([[1.0, 1.0], [1.0, 0.0], [1.0, 0.0]]).view(1, 3, 1, 2)
        >>> [[round(v, 2) + 0.0 for v in pixel] for pixel in to_color_space(white_and_red, "lab")[0, :, 0].T.tolist()]
        [[1.0, 0.0, 0.0], [0.53, 0.8, 0.67]]
    """
    if space == "rgb":
        return image
    if space == "lab":
        return rgb_to_lab(image) / 100.0
    raise ValueError(f"color space: expected one of {COLOR_SPACES}, got {space!r}")
