"""Box scores for every particle at once, from integral images.

An integral image (:mod:`saltorch.features.integral`) turns the sum of a map over any box into four
look-ups, so N particles cost N * O(1).
"""

from __future__ import annotations

import torch

from saltorch.features.integral import box_sum, integral_image

__all__ = ["box_sum", "integral_image", "object_description"]


def object_description(squared_integral: torch.Tensor, boxes: torch.Tensor, min_area: float = 1.0) -> torch.Tensor:
    """Eq. 12: ``F(X) = 1 / (w h) * sum_{p in X} F(p)^2`` for every box.

    Args:
        squared_integral: ``(B, 1, H + 1, W + 1)``, the integral image of the squared fused map,
            ``integral_image(saliency ** 2)``: computed once per frame, shared by all particles.
        boxes: ``(B, N, 4)`` particles.
        min_area: floor on ``w h`` so a degenerate box cannot divide by zero.

    Returns:
        ``(B, N)`` scores in [0, 1] for a map in [0, 1] (the part of a box outside the frame counts as not
        salient), in the integral's dtype.

    Example:
        >>> saliency = torch.zeros(1, 1, 8, 8); saliency[..., 2:4, 2:4] = 1.0
        >>> boxes = torch.tensor([[[2., 2., 2., 2.], [2., 2., 4., 4.]]])
        >>> object_description(integral_image(saliency ** 2), boxes)
        tensor([[1.0000, 0.2500]], dtype=torch.float64)
    """
    if squared_integral.dim() != 4 or squared_integral.shape[1] != 1:
        raise ValueError(
            f"squared_integral: expected (B, 1, H + 1, W + 1), got {tuple(squared_integral.shape)}"
        )
    area = (boxes[..., 2] * boxes[..., 3]).to(squared_integral.dtype).clamp(min=min_area)
    return box_sum(squared_integral, boxes)[..., 0] / area
