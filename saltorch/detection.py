"""Attention establishing: from a saliency map to the box of the salient object.

Issue-2 form: the map is thresholded (Otsu, or a fixed value) and the box is the smallest rectangle holding
``fraction`` of the salient pixels ([Liu07] uses 95 %). Thresholding and box extraction are not
differentiable.
"""

from __future__ import annotations

import math

import torch

from saltorch.features.utils import check_field


def otsu_threshold(maps: torch.Tensor, bins: int = 256) -> torch.Tensor:
    """Otsu's threshold of each map in [0, 1]: the level maximising the between-class variance.

    Args:
        maps: ``(B, 1, H, W)`` in [0, 1].

    Returns:
        ``(B,)`` thresholds in [0, 1].
    """
    check_field(maps, "maps")
    flat = maps.flatten(1).clamp(0, 1)
    index = (flat * (bins - 1)).round().long()
    hist = torch.zeros(flat.shape[0], bins, dtype=torch.float64, device=maps.device)
    hist.scatter_add_(1, index, torch.ones_like(index, dtype=torch.float64))
    prob = hist / hist.sum(dim=1, keepdim=True)
    levels = torch.linspace(0, 1, bins, dtype=torch.float64, device=maps.device)
    omega = prob.cumsum(dim=1)  # weight of the class at or below each level
    mu = (prob * levels).cumsum(dim=1)
    mu_total = mu[:, -1:]
    between = (mu_total * omega - mu) ** 2 / (omega * (1 - omega)).clamp(min=1e-12)
    best = between.argmax(dim=1)
    return levels[best].to(maps.dtype)


def _smallest_box(mask: torch.Tensor, need: float, rows_per_chunk: int = 64) -> tuple[int, int, int, int]:
    """Exact search of the smallest rectangle of a 2-D bool mask with at least ``need`` pixels.

    For every pair of rows (top, bottom) the column prefix sums are non-decreasing, so the narrowest right
    edge for each left edge is one ``searchsorted``: O(H^2 W log W) work, vectorised, chunked over ``top``
    to bound memory. Ties go to the first found (smallest top, then bottom, then left).
    """
    height, width = mask.shape
    integral = torch.zeros(height + 1, width + 1, dtype=torch.float64)
    integral[1:, 1:] = mask.double().cumsum(0).cumsum(1)
    # pixel counts are integers: "at least need" is "at least ceil(need)", searched as ceil(need) - 0.5
    target = math.ceil(need - 1e-9) - 0.5
    best_area, best = float("inf"), (0, 0, width, height)
    bottoms = torch.arange(height + 1)
    for first in range(0, height, rows_per_chunk):
        tops = torch.arange(first, min(first + rows_per_chunk, height))
        columns = integral[None, :, :] - integral[tops][:, None, :]  # (T, H+1, W+1) prefix per row pair
        rights = torch.searchsorted(columns.contiguous(), (columns + target).contiguous())
        lefts = torch.arange(width + 1)
        heights = (bottoms[None, :] - tops[:, None]).clamp(min=0)  # (T, H+1)
        area = heights[:, :, None] * (rights - lefts)
        valid = (rights <= width) & (heights[:, :, None] > 0)
        area = torch.where(valid, area, torch.full_like(area, torch.iinfo(area.dtype).max))
        flat = int(area.argmin())
        value = int(area.flatten()[flat])
        if valid.flatten()[flat] and value < best_area:
            t, b, left = (int(i) for i in torch.unravel_index(torch.tensor(flat), area.shape))
            best_area = value
            best = (left, int(tops[t]), int(rights[t, b, left]) - left, b - int(tops[t]))
    return best


def salient_box(mask: torch.Tensor, fraction: float = 0.95) -> torch.Tensor:
    """The smallest box holding at least ``fraction`` of the mask's salient pixels ([Liu07]).

    Exact (every rectangle is considered, see :func:`_smallest_box`), searched inside the bounding box of
    the mask, which must hold the answer.

    Args:
        mask: ``(B, 1, H, W)`` bool (or 0/1) salient pixels.
        fraction: in (0, 1].

    Returns:
        ``(B, 4)`` float boxes ``(x, y, w, h)``, 0-based pixels; a NaN row for an empty mask.
    """
    if mask.dim() != 4 or mask.shape[1] != 1:
        raise ValueError(f"mask: expected (B, 1, H, W), got {tuple(mask.shape)}")
    if not 0 < fraction <= 1:
        raise ValueError(f"fraction: expected in (0, 1], got {fraction}")
    out = torch.full((mask.shape[0], 4), float("nan"))
    for b, frame in enumerate(mask[:, 0].bool().cpu()):
        rows, cols = frame.any(dim=1).nonzero(), frame.any(dim=0).nonzero()
        if rows.numel() == 0:
            continue
        top, bottom = int(rows[0]), int(rows[-1]) + 1
        left, right = int(cols[0]), int(cols[-1]) + 1
        crop = frame[top:bottom, left:right]
        x, y, w, h = _smallest_box(crop, fraction * float(crop.sum()))
        out[b] = torch.tensor([x + left, y + top, w, h], dtype=torch.float32)
    return out.to(mask.device)


def detect_salient_box(
    saliency: torch.Tensor, threshold: float | None = None, fraction: float = 0.95
) -> torch.Tensor:
    """Box of the salient object in each map: threshold (Otsu when ``None``), then :func:`salient_box`.

    Args:
        saliency: ``(B, 1, H, W)`` in [0, 1].

    Returns:
        ``(B, 4)`` boxes; NaN rows where nothing is salient (a flat map).
    """
    check_field(saliency, "saliency")
    level = otsu_threshold(saliency) if threshold is None else torch.full((saliency.shape[0],), threshold)
    mask = saliency > level.to(saliency)[:, None, None, None]
    return salient_box(mask, fraction)
