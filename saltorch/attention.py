"""Attention (PAPER.md section 7) as plain functions the tracker composes: is the held object still there,
does a new one stand out, where do other objects already hold the map.

Boxes are ``(x, y, w, h)`` pixels; maps ``(B, C, H, W)``.
"""

from __future__ import annotations

import math

import torch

from saltorch.features.integral import box_sum, integral_image

LEFT_FRAME, SALIENCY_DROPPED, WEIGHTS_COLLAPSED = "left_frame", "saliency_dropped", "weights_collapsed"


def fraction_inside(boxes: torch.Tensor, frame_size: tuple[int, int]) -> torch.Tensor:
    """The fraction of each box's area inside the frame: ``(..., 4) -> (...)`` (0 for an empty box)."""
    height, width = frame_size
    x0, y0 = boxes[..., 0], boxes[..., 1]
    x1, y1 = x0 + boxes[..., 2], y0 + boxes[..., 3]
    inside_w = (x1.clamp(0, width) - x0.clamp(0, width)).clamp(min=0)
    inside_h = (y1.clamp(0, height) - y0.clamp(0, height)).clamp(min=0)
    area = boxes[..., 2] * boxes[..., 3]
    return torch.where(area > 0, inside_w * inside_h / area.clamp(min=1e-12), torch.zeros_like(area))


def suppress_boxes(maps: torch.Tensor, boxes: torch.Tensor, enlarge: float = 1.0) -> torch.Tensor:
    """Zero ``maps`` ``(B, C, H, W)`` inside every box of ``boxes`` ``(M, 4)`` grown about its centre by
    ``enlarge``: the pixels another filter already holds. A pixel the box covers in part keeps the part it does
    not cover, so the map changes continuously with the boxes (a hard in/out test let float noise in a box
    flip whole pixel rows from frame to frame)."""
    if boxes.numel() == 0:
        return maps
    height, width = maps.shape[-2:]
    boxes = boxes.to(maps.device, maps.dtype).view(-1, 4)
    centre, size = boxes[:, :2] + boxes[:, 2:] / 2, boxes[:, 2:] * enlarge
    low, high = centre - size / 2, centre + size / 2

    def coverage(count: int, axis: int) -> torch.Tensor:  # (M, count): the part of each pixel inside
        start = torch.arange(count, device=maps.device, dtype=maps.dtype)
        return (torch.minimum(start + 1, high[:, axis : axis + 1]) - torch.maximum(start, low[:, axis : axis + 1])).clamp(0, 1)

    covered = coverage(height, 1)[:, :, None] * coverage(width, 0)[:, None, :]  # (M, H, W)
    return maps * (1 - covered).prod(dim=0)


def pop_out(saliency: torch.Tensor, box: torch.Tensor) -> float:
    """How much a box stands out: the mean saliency inside ``box`` ``(4,)`` over the mean of the whole map
    ``(1, 1, H, W)`` (1: no more salient than the frame on average; 0 for an empty map)."""
    mean = saliency.mean()
    if mean <= 0:
        return 0.0
    inside = box_sum(integral_image(saliency), box.view(1, 1, 4).double())[0, 0, 0]
    area = fraction_inside(box, saliency.shape[-2:]) * box[2] * box[3]
    return float(inside / area.clamp(min=1.0) / mean)


def attention_check(
    value: float, best: float, inside: float, level: float, low_frames: int, settings
) -> tuple[str | None, int]:
    """Is the held object still there? (PAPER.md section 7, the flow chart's "salient object exists?")

    Args:
        value: F (eq. 12) of the estimate on this frame; best: the largest F over the particles.
        inside: the fraction of the estimate inside the frame; level: the running level of F.
        low_frames: how many frames in a row the estimate was already under ``drop_ratio * level``.
        settings: the ``attention`` config section.

    Returns:
        ``(reason, low_frames)``: the reason it is lost (``left_frame``, ``weights_collapsed``,
        ``saliency_dropped``) or ``None``, and the updated count.
    """
    if settings.shift == "none":
        return None, 0
    if inside < settings.min_inside:
        return LEFT_FRAME, 0
    if not math.isfinite(level):  # the first frame followed sets the level
        return None, 0
    floor = settings.drop_ratio * level
    # one low frame is not a loss: the per-frame normalisation and the adaptive weights make F jitter
    low_frames = low_frames + 1 if value < floor else 0
    if low_frames < settings.patience:
        return None, low_frames
    # no particle encloses anything as salient: the weights have nothing left to collapse onto
    return (WEIGHTS_COLLAPSED if best < floor else SALIENCY_DROPPED), 0
