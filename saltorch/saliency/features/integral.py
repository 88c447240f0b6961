"""Integral images and continuous box sums: any box sum of a map in four look-ups.

Boxes are continuous: the integral image is interpolated bilinearly between its grid corners, which is the
exact integral of the piecewise-constant map over the rectangle (partial pixels count by the area covered)
and keeps a box sum continuous, and differentiable, in the box coordinates as well as in the map.
"""

from __future__ import annotations

import cv2
import torch
import torch.nn.functional as F

from saltorch.saliency.features.utils import check_field

__all__ = [
    "box_sum",
    "integral_image",
]


def _check_boxes(boxes: torch.Tensor, batch: int) -> None:
    if boxes.dim() != 3 or boxes.shape[-1] != 4 or boxes.shape[0] != batch:
        raise ValueError(f"boxes: expected (B={batch}, N, 4) as x, y, w, h, got {tuple(boxes.shape)}")


def integral_image(maps: torch.Tensor, dtype: torch.dtype = torch.float64) -> torch.Tensor:
    """Zero-padded integral image: ``out[..., j, i] = sum(maps[..., :j, :i])``.

    Accumulated in ``dtype`` (float64 by default: a float32 cumulative sum over 320 x 240 pixels loses about
    1e-2 on small boxes).

    Args:
        maps: ``(B, C, H, W)``.

    Returns:
        ``(B, C, H + 1, W + 1)`` with a zero first row and column.
    """
    check_field(maps, "maps")
    if _by_opencv(maps, dtype):
        # OpenCV's integral image adds the same numbers in the same order as the two running sums (each row's
        # running sum in float64, plus the row above's), so the same table bit for bit, at about a tenth of
        # their time on a 444x332 region (cv2.integral's generic loop for float64)
        batch, channels, height, width = maps.shape
        out = torch.empty(batch, channels, height + 1, width + 1, dtype=dtype)
        for plane, table in zip(maps.detach().reshape(-1, height, width), out.view(-1, height + 1, width + 1)):
            table.copy_(torch.from_numpy(cv2.integral(plane.contiguous().numpy(), sdepth=cv2.CV_64F)))
        return out
    summed = maps.to(dtype).cumsum(dim=-1).cumsum(dim=-2)
    return F.pad(summed, (1, 0, 1, 0))


def _by_opencv(maps: torch.Tensor, dtype: torch.dtype) -> bool:
    """Whether :func:`integral_image` may use OpenCV's: on the CPU, float maps summed in float64, no gradient
    wanted (a float32 table stays torch's: its passes round to float32 after each running sum, OpenCV's after
    each addition)."""
    return (maps.device.type == "cpu" and dtype == torch.float64 and maps.dtype in (torch.float32, torch.float64)
            and maps.numel() > 0 and not (maps.requires_grad and torch.is_grad_enabled()))


def _sample_corners(integral: torch.Tensor, u: torch.Tensor, v: torch.Tensor) -> torch.Tensor:
    """Bilinear look-up of ``integral (B, C, H+1, W+1)`` at continuous corners ``u, v (B, M)``: ``(B, C, M)``."""
    batch, channels, rows, cols = integral.shape
    u = u.to(integral.dtype).clamp(0, cols - 1)
    v = v.to(integral.dtype).clamp(0, rows - 1)
    left = u.detach().floor().clamp(max=cols - 2).long() if cols > 1 else torch.zeros_like(u, dtype=torch.long)
    top = v.detach().floor().clamp(max=rows - 2).long() if rows > 1 else torch.zeros_like(v, dtype=torch.long)
    fx, fy = u - left, v - top
    right, bottom = (left + 1).clamp(max=cols - 1), (top + 1).clamp(max=rows - 1)
    flat = integral.reshape(batch, channels, rows * cols)

    def at(row: torch.Tensor, col: torch.Tensor) -> torch.Tensor:
        index = (row * cols + col).unsqueeze(1).expand(batch, channels, -1)
        return flat.gather(2, index)

    fx, fy = fx.unsqueeze(1), fy.unsqueeze(1)
    return (
        at(top, left) * (1 - fx) * (1 - fy)
        + at(top, right) * fx * (1 - fy)
        + at(bottom, left) * (1 - fx) * fy
        + at(bottom, right) * fx * fy
    )


def box_sum(integral: torch.Tensor, boxes: torch.Tensor) -> torch.Tensor:
    """Sum of the map over each box, from its integral image; the part of a box outside the map adds 0.

    Args:
        integral: ``(B, C, H + 1, W + 1)`` from :func:`integral_image`.
        boxes: ``(B, N, 4)`` continuous ``(x, y, w, h)`` in pixels.

    Returns:
        ``(B, N, C)`` in the integral's dtype.

    Example: the whole map, two pixels, half of each of two pixels, and a box mostly outside the map.
        >>> integral = integral_image(torch.arange(12.0).view(1, 1, 3, 4))  # rows 0..3, 4..7, 8..11
        >>> boxes = torch.tensor([[[0.0, 0.0, 4.0, 3.0], [1.0, 1.0, 2.0, 1.0], [0.5, 0.0, 1.0, 1.0], [3, 2, 4, 4]]])
        >>> box_sum(integral, boxes)[0, :, 0].tolist()
        [66.0, 11.0, 0.5, 11.0]
    """
    if integral.dim() != 4:
        raise ValueError(f"integral: expected (B, C, H + 1, W + 1), got {tuple(integral.shape)}")
    _check_boxes(boxes, integral.shape[0])
    n = boxes.shape[1]
    x0, y0 = boxes[..., 0], boxes[..., 1]
    x1, y1 = x0 + boxes[..., 2], y0 + boxes[..., 3]
    u = torch.cat([x1, x0, x1, x0], dim=1)
    v = torch.cat([y1, y1, y0, y0], dim=1)
    corners = _sample_corners(integral, u, v).view(integral.shape[0], integral.shape[1], 4, n)
    total = corners[:, :, 0] - corners[:, :, 1] - corners[:, :, 2] + corners[:, :, 3]
    return total.transpose(1, 2)
