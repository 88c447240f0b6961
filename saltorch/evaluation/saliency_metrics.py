"""The salient-object-detection metrics the field reports, as pysodmetrics 1.6.2 (the field's reference library,
``py_sod_metrics``) defines them, so that a figure here is a figure in the literature's tables.

Each map is an 8-bit image (a float map in [0, 1] is rounded to 8 bits, as it is saved) read as pysodmetrics
reads a PNG: divided by 255 and stretched to [0, 1] (MATLAB's ``mapminmax(im2double(...))``); a mask is
foreground where it is above 128 (or ``True``). Per image:

- the F-measure curve (beta^2 = 0.3) and the E-measure curve [Fan18] over the 256 thresholds of the 8-bit
  map (salient where ``level >= t``);
- adaptive F and adaptive E, the map binarised at twice its mean (at most 1);
- MAE, S-measure [Fan17] (alpha = 0.5) and weighted F [Margolin14] (beta = 1).

Over a data set (:class:`SaliencyScores`): **max F** and **mean F** are the maximum and the mean of the
*dataset-mean* F curve (not the mean of each image's best F), max E and mean E likewise; the others are means
over images. ``tests/test_saliency_metrics.py`` checks every figure against pysodmetrics itself.

pysodmetrics is not a dependency: it requires ``opencv-python-headless``, which would shadow the contrib
build's ``cv2`` (and CSRT). The one piece taken from a library is the Euclidean distance transform of weighted
F (SciPy's, whose choice of nearest pixel among equidistant ones the definition depends on).
"""

from __future__ import annotations

import math

import numpy as np
import torch
from scipy.ndimage import convolve, distance_transform_edt

__all__ = [
    "LEVELS",
    "SALIENCY_SCORES",
    "SaliencyScores",
    "adaptive_e_measure",
    "adaptive_f_measure",
    "e_measure_curve",
    "f_measure_curve",
    "normalized_map",
    "s_measure",
    "saliency_scores",
    "weighted_f_measure",
]

LEVELS = 256
EPS = float(np.spacing(1))  # MATLAB's eps, as the reference code adds it
SALIENCY_SCORES = ("max_f", "mean_f", "adaptive_f", "mae", "s_measure", "max_e", "mean_e", "adaptive_e",
                   "weighted_f")
"""The data-set figures of :meth:`SaliencyScores.results`, in the order the tables give them."""


def normalized_map(saliency: np.ndarray | torch.Tensor, mask: np.ndarray | torch.Tensor) -> tuple[np.ndarray, np.ndarray]:
    """A map and its mask as the metrics read them.

    Args:
        saliency: ``(H, W)`` uint8 map, or float in [0, 1] (rounded to 8 bits: the PNG it is saved as).
        mask: ``(H, W)`` bool, or uint8 (foreground above 128).

    Returns:
        ``(H, W)`` float64 map in [0, 1] stretched to its full range (a flat map keeps its value), and the bool
        mask.

    Raises:
        ValueError: shapes that differ or are not 2-D, an empty map, or a float map outside [0, 1] or not finite.

    Example:
        >>> pred, gt = normalized_map(np.array([[51, 102], [153, 204]], np.uint8), np.array([[0, 255], [0, 255]], np.uint8))
        >>> pred.round(4).tolist(), gt.tolist()
        ([[0.0, 0.3333], [0.6667, 1.0]], [[False, True], [False, True]])
    """
    saliency = saliency.detach().cpu().numpy() if isinstance(saliency, torch.Tensor) else np.asarray(saliency)
    mask = mask.detach().cpu().numpy() if isinstance(mask, torch.Tensor) else np.asarray(mask)
    if saliency.ndim != 2 or saliency.shape != mask.shape:
        raise ValueError(f"saliency map {saliency.shape} and mask {mask.shape}: expected the same (H, W)")
    if saliency.size == 0:
        raise ValueError("saliency map is empty")
    if saliency.dtype != np.uint8:
        values = saliency.astype(np.float64)
        if not np.isfinite(values).all() or values.min() < 0 or values.max() > 1:
            raise ValueError("saliency map: expected uint8, or finite floats in [0, 1]")
        saliency = np.round(values * 255).astype(np.uint8)
    gt = mask if mask.dtype == bool else mask > 128
    pred = saliency / 255
    low, high = pred.min(), pred.max()
    if high != low:
        pred = (pred - low) / (high - low)
    return pred, gt


def _foreground_counts(pred: np.ndarray, gt: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Foreground and background pixels at or above each threshold, ``(256,)`` each, from threshold 255 down to
    0 (the reference's order; the curves' maxima and means do not depend on it)."""
    levels = (pred * 255).astype(np.uint8)  # truncated, as the reference does
    foreground = np.bincount(levels[gt], minlength=LEVELS)
    background = np.bincount(levels[~gt], minlength=LEVELS)
    return np.cumsum(foreground[::-1]), np.cumsum(background[::-1])


def _f_measure(precision, recall, beta2: float):
    numerator = (1 + beta2) * precision * recall
    return numerator / np.where(numerator == 0, 1, beta2 * precision + recall)


def f_measure_curve(pred: np.ndarray, gt: np.ndarray, beta2: float = 0.3) -> np.ndarray:
    """``(256,)`` F-measure of the map binarised at each threshold (``pred``, ``gt`` from :func:`normalized_map`);
    0 where nothing salient is hit.

    Example:
        >>> pred, gt = normalized_map(np.array([[0, 255], [128, 0]], np.uint8), np.array([[0, 1], [1, 0]], bool))
        >>> curve = f_measure_curve(pred, gt)
        >>> float(curve.max()), round(float(curve[-1]), 6)  # all four salient at threshold 0: P = 1/2, R = 1
        (1.0, 0.565217)
    """
    true_positive, false_positive = _foreground_counts(pred, gt)
    predicted = true_positive + false_positive
    precision = true_positive / np.where(predicted == 0, 1, predicted)
    recall = true_positive / max(np.count_nonzero(gt), 1)
    return _f_measure(precision, recall, beta2)


def adaptive_f_measure(pred: np.ndarray, gt: np.ndarray, beta2: float = 0.3) -> float:
    """F-measure of the map binarised at twice its mean (at most 1)."""
    binary = pred >= min(2 * pred.mean(), 1)
    hit = np.count_nonzero(binary & gt)
    if hit == 0:
        return 0.0
    precision, recall = hit / np.count_nonzero(binary), hit / np.count_nonzero(gt)
    return float((1 + beta2) * precision * recall / (beta2 * precision + recall))


def _enhanced_alignment(hit, false_alarm, gt_size: int, gt_foreground: int):
    """The E-measure of binarised maps with ``hit`` foreground pixels on the object and ``false_alarm`` off it
    (arrays or numbers): the enhanced alignment matrix summed over its four parts, over ``gt_size - 1``."""
    predicted = hit + false_alarm
    if gt_foreground == 0:
        total = gt_size - predicted
    elif gt_foreground == gt_size:
        total = predicted
    else:
        miss = gt_foreground - hit
        parts = (hit, false_alarm, miss, gt_size - predicted - miss)
        mean_pred, mean_gt = predicted / gt_size, gt_foreground / gt_size
        pairs = ((1 - mean_pred, 1 - mean_gt), (1 - mean_pred, -mean_gt), (-mean_pred, 1 - mean_gt),
                 (-mean_pred, -mean_gt))
        total = 0
        for count, (a, b) in zip(parts, pairs):
            alignment = 2 * a * b / (a * a + b * b + EPS)
            total = total + (alignment + 1) ** 2 / 4 * count
    return total / (gt_size - 1 + EPS)


def e_measure_curve(pred: np.ndarray, gt: np.ndarray) -> np.ndarray:
    """``(256,)`` E-measure [Fan18] of the map binarised at each threshold."""
    hit, false_alarm = _foreground_counts(pred, gt)
    return np.asarray(_enhanced_alignment(hit, false_alarm, gt.size, int(np.count_nonzero(gt))), dtype=np.float64)


def adaptive_e_measure(pred: np.ndarray, gt: np.ndarray) -> float:
    """E-measure of the map binarised at twice its mean (at most 1)."""
    binary = pred >= min(2 * pred.mean(), 1)
    hit = np.count_nonzero(binary & gt)
    return float(_enhanced_alignment(hit, np.count_nonzero(binary) - hit, gt.size, int(np.count_nonzero(gt))))


def _object_similarity(values: np.ndarray) -> float:
    mean = values.mean()
    spread = values.std(ddof=1) if values.size > 1 else 0.0
    return 2 * mean / (mean * mean + 1 + spread + EPS)


def _region_similarity(pred: np.ndarray, gt: np.ndarray) -> float:
    """SSIM of one quadrant as S-measure defines it (one window: the whole quadrant)."""
    count = pred.size
    if count == 0:  # an empty quadrant has no weight (the reference gives NaN times 0 there)
        return 0.0
    x, y = pred.mean(), gt.mean()
    variance_x = ((pred - x) ** 2).sum() / (count - 1 + EPS)
    variance_y = ((gt - y) ** 2).sum() / (count - 1 + EPS)
    covariance = ((pred - x) * (gt - y)).sum() / (count - 1 + EPS)
    alpha = 4 * x * y * covariance
    beta = (x * x + y * y) * (variance_x + variance_y)
    if alpha != 0:
        return alpha / (beta + EPS)
    return 1.0 if beta == 0 else 0.0


def s_measure(pred: np.ndarray, gt: np.ndarray, alpha: float = 0.5) -> float:
    """Structure measure [Fan17]: ``alpha`` object-aware plus ``1 - alpha`` region-aware similarity (the four
    quadrants around the object's centroid, weighted by area); ``1 - mean`` of the map for an empty mask, its
    mean for a full one.

    Example:
        >>> gt = np.zeros((8, 8), bool); gt[2:6, 2:6] = True
        >>> round(s_measure(gt.astype(float), gt), 6), round(s_measure(1 - gt.astype(float), gt), 6)
        (1.0, 0.0)
    """
    share = gt.mean()
    if share == 0:
        return float(1 - pred.mean())
    if share == 1:
        return float(pred.mean())
    foreground = _object_similarity(pred[gt]) * share
    background = _object_similarity((1 - pred)[~gt]) * (1 - share)
    object_score = foreground + background
    height, width = gt.shape
    # the centroid, 1-based as in the MATLAB original, so that quadrant [0, cy) holds row cy - 1
    cy, cx = (int(v) + 1 for v in np.argwhere(gt).mean(axis=0).round())
    truth = gt.astype(np.float64)
    region_score = 0.0
    for rows, cols in ((slice(0, cy), slice(0, cx)), (slice(0, cy), slice(cx, width)),
                       (slice(cy, height), slice(0, cx)), (slice(cy, height), slice(cx, width))):
        weight = pred[rows, cols].size / gt.size
        region_score += _region_similarity(pred[rows, cols], truth[rows, cols]) * weight
    return float(max(0.0, alpha * object_score + (1 - alpha) * region_score))


def _matlab_gaussian(size: int = 7, sigma: float = 5.0) -> np.ndarray:
    """MATLAB's ``fspecial('gaussian', size, sigma)``."""
    half = (size - 1) / 2
    y, x = np.ogrid[-half:half + 1, -half:half + 1]
    kernel = np.exp(-(x * x + y * y) / (2 * sigma * sigma))
    kernel[kernel < np.finfo(kernel.dtype).eps * kernel.max()] = 0
    return kernel / kernel.sum()


def weighted_f_measure(pred: np.ndarray, gt: np.ndarray, beta2: float = 1.0) -> float:
    """Weighted F-measure [Margolin14]: errors spread along the object's edge (a background pixel takes the error
    of its nearest object pixel, then a 7 x 7 Gaussian of sigma 5) and weighted up with the distance from the
    object; 0 for an empty mask."""
    if not gt.any():
        return 0.0
    distance, (rows, cols) = distance_transform_edt(~gt, return_indices=True)
    error = np.abs(pred - gt)
    spread = error.copy()
    spread[~gt] = error[rows[~gt], cols[~gt]]
    smoothed = convolve(spread, weights=_matlab_gaussian(), mode="constant", cval=0)
    least = np.where(gt & (smoothed < error), smoothed, error)
    importance = np.where(gt, 1.0, 2 - np.exp(math.log(0.5) / 5 * distance))
    weighted = least * importance
    true_positive = gt.sum() - weighted[gt].sum()
    false_positive = weighted[~gt].sum()
    recall = 1 - weighted[gt].mean()
    precision = true_positive / (true_positive + false_positive + EPS)
    return float((1 + beta2) * recall * precision / (recall + beta2 * precision + EPS))


def saliency_scores(saliency: np.ndarray | torch.Tensor, mask: np.ndarray | torch.Tensor) -> dict[str, object]:
    """Every per-image score of one map: ``f_curve`` and ``e_curve`` ``(256,)``, ``adaptive_f``, ``adaptive_e``,
    ``mae``, ``s_measure``, ``weighted_f`` (what :class:`SaliencyScores` averages)."""
    pred, gt = normalized_map(saliency, mask)
    return {
        "f_curve": f_measure_curve(pred, gt),
        "e_curve": e_measure_curve(pred, gt),
        "adaptive_f": adaptive_f_measure(pred, gt),
        "adaptive_e": adaptive_e_measure(pred, gt),
        "mae": float(np.abs(pred - gt).mean()),
        "s_measure": s_measure(pred, gt),
        "weighted_f": weighted_f_measure(pred, gt),
    }


class SaliencyScores:
    """The data-set figures of one map over images: :meth:`add` each image's map (or its
    :func:`saliency_scores`), then :meth:`results`.

    Example:
        >>> gt = np.zeros((16, 16), bool); gt[4:12, 4:12] = True
        >>> scores = SaliencyScores()
        >>> for saliency in (gt.astype(float), np.full((16, 16), 0.5)):
        ...     _ = scores.add(saliency, gt)
        >>> {k: round(v, 3) for k, v in scores.results().items()}["max_f"], len(scores)
        (0.651, 2)
    """

    def __init__(self) -> None:
        self.images: list[dict[str, object]] = []

    def __len__(self) -> int:
        return len(self.images)

    def add(self, saliency: np.ndarray | torch.Tensor | None = None, mask: np.ndarray | torch.Tensor | None = None,
            scores: dict[str, object] | None = None) -> dict[str, object]:
        """Score one image's map against its mask (or take its ``scores`` as :func:`saliency_scores` gave them);
        returns the image's scores."""
        if scores is None:
            scores = saliency_scores(saliency, mask)
        self.images.append(scores)
        return scores

    def results(self) -> dict[str, float]:
        """:data:`SALIENCY_SCORES` over the images added (NaN for none)."""
        if not self.images:
            return {name: math.nan for name in SALIENCY_SCORES}
        f_curve = np.mean([np.asarray(s["f_curve"], np.float64) for s in self.images], axis=0)
        e_curve = np.mean([np.asarray(s["e_curve"], np.float64) for s in self.images], axis=0)
        mean = {name: float(np.mean([s[name] for s in self.images]))
                for name in ("adaptive_f", "mae", "s_measure", "adaptive_e", "weighted_f")}
        return {"max_f": float(f_curve.max()), "mean_f": float(f_curve.mean()), "adaptive_f": mean["adaptive_f"],
                "mae": mean["mae"], "s_measure": mean["s_measure"], "max_e": float(e_curve.max()),
                "mean_e": float(e_curve.mean()), "adaptive_e": mean["adaptive_e"], "weighted_f": mean["weighted_f"]}
