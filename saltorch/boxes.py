"""Box geometry shared by the tracker and its evaluation: intersection over union and centre distance.

Pixel convention (the got10k toolkit's): a box ``(x, y, w, h)`` is the continuous rectangle
``[x, x + w) x [y, y + h)``, so its area is ``w * h`` and its centre ``(x + w / 2, y + h / 2)``, with no
``+1`` / ``-1`` terms. A box with NaN (a tracker's "no target") has IoU 0 and an infinite centre distance.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import torch

__all__ = ["center_error", "iou"]


def _as_boxes(boxes: torch.Tensor | Sequence, name: str) -> torch.Tensor:
    boxes = torch.as_tensor(boxes, dtype=torch.float64)
    if boxes.shape[-1:] != (4,):
        raise ValueError(f"{name}: expected boxes (..., 4) as x, y, w, h, got shape {tuple(boxes.shape)}")
    return boxes


def iou(boxes1: torch.Tensor, boxes2: torch.Tensor) -> torch.Tensor:
    """Intersection over union of matching boxes.

    Args:
        boxes1: ``(..., 4)`` boxes ``(x, y, w, h)``.
        boxes2: ``(..., 4)`` boxes, broadcastable with ``boxes1``.

    Returns:
        ``(...)`` float64 IoU in [0, 1]; 0 where either box has NaN or zero area.

    Example:
        >>> iou(torch.tensor([0., 0., 2., 2.]), torch.tensor([1., 0., 2., 2.])).item()
        0.3333333333333333
    """
    a, b = _as_boxes(boxes1, "boxes1"), _as_boxes(boxes2, "boxes2")
    left = torch.maximum(a[..., 0], b[..., 0])
    top = torch.maximum(a[..., 1], b[..., 1])
    right = torch.minimum(a[..., 0] + a[..., 2], b[..., 0] + b[..., 2])
    bottom = torch.minimum(a[..., 1] + a[..., 3], b[..., 1] + b[..., 3])
    inter = (right - left).clamp(min=0) * (bottom - top).clamp(min=0)
    union = a[..., 2] * a[..., 3] + b[..., 2] * b[..., 3] - inter
    out = inter / union
    return torch.where(torch.isfinite(out) & (union > 0), out, torch.zeros_like(out))


def center_error(boxes1: torch.Tensor, boxes2: torch.Tensor) -> torch.Tensor:
    """Euclidean distance between box centres ``(x + w / 2, y + h / 2)``, ``(...)`` float64; inf with NaN.

    Example:
        >>> center_error(torch.tensor([[0., 0., 10., 10.], [3., 4., 10., 10.]]), torch.tensor([0., 0., 10., 10.]))
        tensor([0., 5.], dtype=torch.float64)
    """
    a, b = _as_boxes(boxes1, "boxes1"), _as_boxes(boxes2, "boxes2")
    center_a = a[..., :2] + a[..., 2:] / 2
    center_b = b[..., :2] + b[..., 2:] / 2
    out = torch.linalg.vector_norm(center_a - center_b, dim=-1)
    return torch.where(torch.isnan(out), torch.full_like(out, math.inf), out)
