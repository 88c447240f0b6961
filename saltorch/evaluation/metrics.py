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

from saltorch.boxes import _as_boxes, center_error, iou

__all__ = [
    "PRECISION_THRESHOLDS",
    "SALIENCY_LEVELS",
    "SUCCESS_THRESHOLDS",
    "box_pixel_scores",
    "evaluate",
    "f_measure",
    "max_f_measure",
    "mean_absolute_error",
    "precision_at",
    "precision_curve",
    "precision_recall_curve",
    "roc_auc",
    "success_auc",
    "success_curve",
]

SUCCESS_THRESHOLDS = torch.linspace(0.0, 1.0, 21, dtype=torch.float64)
PRECISION_THRESHOLDS = torch.arange(0, 51, dtype=torch.float64)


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

    Example: a perfect frame, one at IoU 1/3, a miss, and a frame without a target (skipped).
        >>> predicted = torch.tensor([[0., 0., 10., 10.], [5., 0., 10., 10.], [30., 0., 10., 10.], [0., 0., 10., 10.]])
        >>> truth = torch.tensor([[0., 0., 10., 10.]] * 3 + [[math.nan] * 4])
        >>> curve = success_curve(predicted, truth)
        >>> [round(float(curve[i]), 3) for i in (0, 6, 7, 20)]  # thresholds 0, 0.3, 0.35, 1
        [0.667, 0.667, 0.333, 0.0]
    """
    predicted, groundtruth = _check_pair(predicted, groundtruth)
    present = _present(groundtruth)
    if not present.any():
        return torch.zeros_like(SUCCESS_THRESHOLDS)
    overlaps = iou(predicted[present], groundtruth[present])
    return (overlaps[:, None] > SUCCESS_THRESHOLDS[None, :]).double().mean(dim=0)


def success_auc(predicted: torch.Tensor, groundtruth: torch.Tensor) -> float:
    """Area under the success curve: its mean over the 21 thresholds (got10k, OTB).

    Example: a perfect frame is above 20 of the 21 thresholds (all but 1), one at IoU 1/3 above 7 (0 .. 0.3):
        >>> truth = torch.tensor([[0., 0., 10., 10.]] * 2)
        >>> predicted = torch.tensor([[0., 0., 10., 10.], [5., 0., 10., 10.]])
        >>> success_auc(predicted, truth) == (20 + 7) / 42
        True
    """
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
    """Fraction of frames with centre error at most ``threshold`` pixels (OTB's precision at 20 px).

    Example: centre errors 0, 5 and 30 px.
        >>> predicted = torch.tensor([[0., 0., 10., 10.], [5., 0., 10., 10.], [30., 0., 10., 10.]])
        >>> truth = torch.tensor([[0., 0., 10., 10.]] * 3)
        >>> precision_at(predicted, truth), precision_at(predicted, truth, threshold=4.0)
        (0.6666666666666666, 0.3333333333333333)
    """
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


# --------------------------------------------------------------------------------------------------------
# saliency maps against ground-truth masks ([Liu07], the salient-object benchmarks)

SALIENCY_LEVELS = 256  # maps are scored as the 8-bit images they are saved as


def _check_map_and_mask(saliency: torch.Tensor, mask: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    saliency, mask = torch.as_tensor(saliency), torch.as_tensor(mask)
    if saliency.shape != mask.shape:
        raise ValueError(f"saliency map {tuple(saliency.shape)} and mask {tuple(mask.shape)} differ in shape")
    if saliency.numel() == 0:
        raise ValueError("saliency map is empty")
    if not torch.isfinite(saliency.double()).all() or saliency.min() < 0 or saliency.max() > 1:
        raise ValueError("saliency map: expected finite values in [0, 1]")
    return saliency.double().flatten(), mask.bool().flatten()


def _levels(saliency: torch.Tensor) -> torch.Tensor:
    return (saliency * (SALIENCY_LEVELS - 1)).round().long()


def mean_absolute_error(saliency: torch.Tensor, mask: torch.Tensor) -> float:
    """MAE between a map in [0, 1] and a binary mask of the same shape."""
    saliency, mask = _check_map_and_mask(saliency, mask)
    return (saliency - mask.double()).abs().mean().item()


def precision_recall_curve(saliency: torch.Tensor, mask: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Precision and recall of the map binarised at each 8-bit level ``t`` (salient where ``level >= t``),
    ``t = 0 .. 255``: two ``(256,)`` float64 tensors. Precision is 1 where nothing is predicted salient."""
    saliency, mask = _check_map_and_mask(saliency, mask)
    levels = _levels(saliency)
    positives = torch.bincount(levels[mask], minlength=SALIENCY_LEVELS).double()
    negatives = torch.bincount(levels[~mask], minlength=SALIENCY_LEVELS).double()
    # pixels at or above each level: reversed cumulative sums
    true_positive = positives.flip(0).cumsum(0).flip(0)
    predicted = true_positive + negatives.flip(0).cumsum(0).flip(0)
    precision = torch.where(predicted > 0, true_positive / predicted.clamp(min=1), torch.ones_like(predicted))
    recall = true_positive / max(float(mask.sum()), 1.0)
    return precision, recall


def f_measure(precision: torch.Tensor | float, recall: torch.Tensor | float, beta2: float = 0.3):
    """``(1 + beta^2) P R / (beta^2 P + R)``, 0 where P and R are both 0 (beta^2 = 0.3 as [Liu07])."""
    precision, recall = torch.as_tensor(precision, dtype=torch.float64), torch.as_tensor(recall, dtype=torch.float64)
    denominator = beta2 * precision + recall
    value = torch.where(denominator > 0, (1 + beta2) * precision * recall / denominator.clamp(min=1e-300), torch.zeros_like(denominator))
    return value if value.dim() else value.item()


def max_f_measure(saliency: torch.Tensor, mask: torch.Tensor, beta2: float = 0.3) -> float:
    """The largest F-measure over the 256 thresholds of the 8-bit map (0 for an empty mask)."""
    precision, recall = precision_recall_curve(saliency, mask)
    return f_measure(precision, recall, beta2).max().item()


def roc_auc(saliency: torch.Tensor, mask: torch.Tensor) -> float:
    """Area under the ROC curve of the 8-bit map: the probability that a salient pixel scores above a background
    pixel, ties counting one half (exact Mann-Whitney statistic). NaN-free: 0.5 when either class is empty."""
    saliency, mask = _check_map_and_mask(saliency, mask)
    levels = _levels(saliency)
    positives = torch.bincount(levels[mask], minlength=SALIENCY_LEVELS).double()
    negatives = torch.bincount(levels[~mask], minlength=SALIENCY_LEVELS).double()
    n_pos, n_neg = positives.sum(), negatives.sum()
    if n_pos == 0 or n_neg == 0:
        return 0.5
    below = torch.cat([torch.zeros(1, dtype=torch.float64), negatives.cumsum(0)[:-1]])  # negatives under each level
    return ((positives * (below + 0.5 * negatives)).sum() / (n_pos * n_neg)).item()


def box_pixel_scores(predicted: torch.Tensor, truth: torch.Tensor, beta2: float = 0.3) -> dict[str, float]:
    """Precision, recall and F-measure of the pixels of a predicted box against a true box ([Liu07]):
    precision = overlap / predicted area, recall = overlap / true area. A NaN prediction scores 0."""
    predicted, truth = _as_boxes(predicted, "predicted"), _as_boxes(truth, "truth")
    if torch.isnan(predicted).any() or torch.isnan(truth).any():
        return {"box_precision": 0.0, "box_recall": 0.0, "box_f": 0.0}
    left, top = torch.maximum(predicted[0], truth[0]), torch.maximum(predicted[1], truth[1])
    right = torch.minimum(predicted[0] + predicted[2], truth[0] + truth[2])
    bottom = torch.minimum(predicted[1] + predicted[3], truth[1] + truth[3])
    overlap = ((right - left).clamp(min=0) * (bottom - top).clamp(min=0)).item()
    precision = overlap / max((predicted[2] * predicted[3]).item(), 1e-12)
    recall = overlap / max((truth[2] * truth[3]).item(), 1e-12)
    return {"box_precision": precision, "box_recall": recall, "box_f": f_measure(precision, recall, beta2)}
