"""Tracking scores as the OTB toolkits report them: IoU, success curve and AUC, precision, centre error.

Pixel convention (the got10k toolkit's): a box ``(x, y, w, h)`` is the continuous rectangle
``[x, x + w) x [y, y + h)``, so its area is ``w * h`` and its centre ``(x + w / 2, y + h / 2)``, with no
``+1`` / ``-1`` terms. 0-based or 1-based makes no difference to any score here, as long as prediction and
ground truth share the origin.

Absent frames: a ground-truth row of NaN (target out of view) is skipped, as the OTB toolkits do. A
prediction of NaN (tracker says "no target") on a frame where the target is present counts as a failure:
IoU 0 and an infinite centre error.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import torch

SUCCESS_THRESHOLDS = torch.linspace(0.0, 1.0, 21, dtype=torch.float64)
PRECISION_THRESHOLDS = torch.arange(0, 51, dtype=torch.float64)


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
    """Euclidean distance between box centres ``(x + w / 2, y + h / 2)``, ``(...)`` float64; inf with NaN."""
    a, b = _as_boxes(boxes1, "boxes1"), _as_boxes(boxes2, "boxes2")
    centre_a = a[..., :2] + a[..., 2:] / 2
    centre_b = b[..., :2] + b[..., 2:] / 2
    out = torch.linalg.vector_norm(centre_a - centre_b, dim=-1)
    return torch.where(torch.isnan(out), torch.full_like(out, math.inf), out)


def _present(groundtruth: torch.Tensor) -> torch.Tensor:
    return ~torch.isnan(groundtruth).any(dim=-1)


def _check_pair(predicted: torch.Tensor, groundtruth: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    predicted, groundtruth = _as_boxes(predicted, "predicted"), _as_boxes(groundtruth, "groundtruth")
    if predicted.shape != groundtruth.shape or predicted.dim() != 2:
        raise ValueError(
            f"expected predicted and groundtruth both (T, 4), got {tuple(predicted.shape)} and "
            f"{tuple(groundtruth.shape)}"
        )
    return predicted, groundtruth


def success_curve(predicted: torch.Tensor, groundtruth: torch.Tensor) -> torch.Tensor:
    """OTB success curve: the fraction of frames whose IoU is strictly above each threshold 0, 0.05, ..., 1.

    Args:
        predicted: ``(T, 4)`` tracker boxes.
        groundtruth: ``(T, 4)`` boxes, NaN rows skipped.

    Returns:
        ``(21,)`` float64; all zeros when no frame has a target.
    """
    predicted, groundtruth = _check_pair(predicted, groundtruth)
    present = _present(groundtruth)
    if not present.any():
        return torch.zeros_like(SUCCESS_THRESHOLDS)
    overlaps = iou(predicted[present], groundtruth[present])
    return (overlaps[:, None] > SUCCESS_THRESHOLDS[None, :]).double().mean(dim=0)


def success_auc(predicted: torch.Tensor, groundtruth: torch.Tensor) -> float:
    """Area under the success curve: its mean over the 21 thresholds (got10k, OTB)."""
    return success_curve(predicted, groundtruth).mean().item()


def precision_curve(predicted: torch.Tensor, groundtruth: torch.Tensor) -> torch.Tensor:
    """Fraction of frames whose centre error is at most each threshold 0, 1, ..., 50 px: ``(51,)`` float64."""
    predicted, groundtruth = _check_pair(predicted, groundtruth)
    present = _present(groundtruth)
    if not present.any():
        return torch.zeros_like(PRECISION_THRESHOLDS)
    errors = center_error(predicted[present], groundtruth[present])
    return (errors[:, None] <= PRECISION_THRESHOLDS[None, :]).double().mean(dim=0)


def precision_at(predicted: torch.Tensor, groundtruth: torch.Tensor, threshold: float = 20.0) -> float:
    """Fraction of frames with centre error at most ``threshold`` pixels (OTB's precision at 20 px)."""
    predicted, groundtruth = _check_pair(predicted, groundtruth)
    present = _present(groundtruth)
    if not present.any():
        return 0.0
    return (center_error(predicted[present], groundtruth[present]) <= threshold).double().mean().item()


def evaluate(
    predicted: torch.Tensor, groundtruth: torch.Tensor, seconds_per_frame: Sequence[float] | None = None
) -> dict[str, float]:
    """All scores of one clip: ``auc``, ``precision_20``, ``center_error`` (mean, finite frames),
    ``mean_iou``, ``fps`` (frames over summed time), ``frames`` (all) and ``frames_scored`` (target present).
    """
    predicted, groundtruth = _check_pair(predicted, groundtruth)
    present = _present(groundtruth)
    errors = center_error(predicted[present], groundtruth[present])
    finite = errors[torch.isfinite(errors)]
    total_time = float(sum(seconds_per_frame)) if seconds_per_frame is not None else 0.0
    return {
        "auc": success_auc(predicted, groundtruth),
        "precision_20": precision_at(predicted, groundtruth, 20.0),
        "center_error": finite.mean().item() if finite.numel() else math.inf,
        "mean_iou": iou(predicted[present], groundtruth[present]).mean().item() if present.any() else 0.0,
        "fps": len(seconds_per_frame) / total_time if total_time > 0 else 0.0,
        "frames": int(predicted.shape[0]),
        "frames_scored": int(present.sum()),
    }
