"""Sparse motion and the dense motion field of PAPER.md section 2 ([Liu08]).

Pipeline: points on the previous frame (:func:`shi_tomasi_points` or :func:`grid_points`), tracked into the next
frame by pyramidal Lucas-Kanade (:func:`pyramidal_lucas_kanade`, Bouguet's method as in OpenCV's
``calcOpticalFlowPyrLK``; :func:`track_points` picks the torch or the OpenCV backend), then the "lighting" step
(:func:`splat_flow`): a Gaussian spot around each tracked point, normalised, so that moving areas become one
connected dense field ``(B, 2, H, W)``. :func:`motion_field` runs the chain.

Conventions (shared by every function here):

- frames are ``(B, 1, H, W)`` grey levels in [0, 1]; points are ``(x, y)`` in pixels with pixel centres at
  integer coordinates (``(0, 0)`` is the centre of the top-left pixel);
- a displacement field has channel 0 = x (columns), channel 1 = y (rows).

How the torch tracker matches OpenCV (lkpyramid.cpp, checked against ``cv2.calcOpticalFlowPyrLK``):

- **Derivative scale.** OpenCV takes Scharr derivatives (``[3, 10, 3] x [-1, 0, 1]``, unnormalised, reflect-101
  border inside the image, zero outside it) of the 8-bit image as int16, bilinearly samples them and the window
  intensities (the latter at 5 extra bits: ``32 * I``), and sums the products with a ``2^-20`` factor. That is,
  in floating point, the gradient is ``Scharr(255 * I) / 1024`` and the temporal difference ``255 * (J - I) / 32``;
  the Newton step ``-G^-1 b`` does not depend on the scale but the min-eigenvalue test does, and with this scale
  ``lambda_min(G) / win_size^2`` equals the value OpenCV returns with ``OPTFLOW_LK_GET_MIN_EIGENVALS``.
- **Borders.** The previous and next images are read with a reflect-101 border, the derivatives with a zero
  border (OpenCV pads every level by ``win_size`` that way). A window is usable at a level while its top-left
  integer corner ``floor(p - (win_size - 1) / 2)`` lies in ``[-win_size, side)`` on both axes (OpenCV's test, for
  the previous window once per level and for the next window at every Newton step). A failure at a coarse
  level only skips the level (the guess is carried down unchanged); at the finest level it sets status False.
  On top of OpenCV's rule, saltorch sets status False when the start point or the tracked point lies outside
  the image ``[0, W - 1] x [0, H - 1]`` (OpenCV tracks points up to about ``win_size / 2`` outside the image,
  from its padded border), or when a value is not finite: both backends apply that rule.
- **Batching.** All frame pairs and points at once: a window is gathered per point (no loop over points);
  points stop iterating one by one (a stopped point's step is masked to zero) and the working set is compacted
  once a good share has stopped, so the loops run over levels and Newton steps only.
- **Iterations.** Per level up to ``iterations`` Newton steps, stopping when the squared step ``<= epsilon^2``,
  and OpenCV's oscillation rule: when a step nearly undoes the previous one (both components of their sum
  under 0.01 px), go back half a step and stop.
- **Pyramids.** OpenCV's ``maxLevel`` counts the levels above the original and drops the levels whose side is not
  larger than ``win_size``. Two pyramids, which agree with OpenCV equally well at the finest level (the coarse
  levels only seed it; tests/test_features_flow.py checks both against OpenCV on real frames; figures:
  docs/feature_choices.md):

  * ``pyramid="opencv"`` (the default): OpenCV's pyrDown rebuilt in torch (5x5 ``[1 4 6 4 1] / 16`` blur with
    a reflect-101 border, every second pixel, side ``(side + 1) // 2``, ``x_l = x / 2^l``, the guess doubled
    per level). Chosen as the default for speed: computed only at the kept pixels, it is several times
    cheaper than kornia's 5x5 convolution, a visible share of a tracking call.
  * ``pyramid="kornia"``: kornia's ``build_pyramid`` (blur and bilinear halving to ``floor(side / 2)``; pixel
    centres map by ``x_l = (x + 0.5) * s_l - 0.5`` with ``s_l = side_l / side``, the guess scaled by
    ``side_l / side_{l+1}``, which is 2 for even sides).
- Not reproduced: OpenCV's integer rounding of the bilinear weights (14 bits), of the window intensities and
  derivatives, and of its 8-bit pyramid levels; these account for most of the small remaining differences.
"""

from __future__ import annotations

import math
from typing import Literal

import cv2
import numpy as np
import torch
import torch.nn.functional as F
from kornia.feature import gftt_response
from kornia.filters import filter2d_separable
from kornia.geometry.transform import build_pyramid

from saltorch.saliency.features.utils import FeatureModule, check_field

__all__ = [
    "Backend",
    "LucasKanade",
    "MotionField",
    "PyramidMode",
    "SplatFlow",
    "grid_points",
    "motion_field",
    "opencv_pyramid",
    "pyramidal_lucas_kanade",
    "scharr_gradient",
    "shi_tomasi_points",
    "splat_flow",
    "track_points",
]

# OpenCV's fixed-point scales, written as floating-point factors on [0, 1] images (module docstring)
_GRADIENT_SCALE = 255.0 / 1024.0
_INTENSITY_SCALE = 255.0 / 32.0
# OpenCV's determinant floor (float32 machine epsilon) and its oscillation threshold, in pixels
_DET_EPSILON = 1.1920928955078125e-07
_OSCILLATION = 0.01

Backend = Literal["torch", "opencv"]
PyramidMode = Literal["kornia", "opencv"]


# ----------------------------------------------------------------------------------------------- input checks


def _check_frames(frames: torch.Tensor, name: str) -> None:
    check_field(frames, name)
    if frames.shape[1] != 1:
        raise ValueError(f"{name}: expected grey frames (B, 1, H, W), got {tuple(frames.shape)}")
    if frames.shape[0] < 1 or frames.shape[-1] < 1 or frames.shape[-2] < 1:
        raise ValueError(f"{name}: expected at least one non-empty frame, got {tuple(frames.shape)}")


def _check_pair(prev: torch.Tensor, next: torch.Tensor | None) -> None:
    if next is None:
        raise ValueError("next: a frame pair is needed (prev, next); got a single frame")
    _check_frames(prev, "prev")
    _check_frames(next, "next")
    if prev.shape != next.shape:
        raise ValueError(f"prev and next: expected the same shape, got {tuple(prev.shape)} and {tuple(next.shape)}")
    if prev.dtype != next.dtype or prev.device != next.device:
        raise ValueError(f"prev and next: expected the same dtype and device, got {prev.dtype} and {next.dtype}")


def _check_points(points: torch.Tensor, batch: int) -> torch.Tensor:
    """(B, P, 2) as given, or (P, 2) shared by the batch; returns (B, P, 2). NaN is allowed (status False)."""
    if not isinstance(points, torch.Tensor):
        raise ValueError(f"points: expected a tensor (B, P, 2), got {type(points).__name__}")
    if points.dim() == 2:
        points = points.unsqueeze(0).expand(batch, -1, -1)
    if points.dim() != 3 or points.shape[-1] != 2:
        raise ValueError(f"points: expected shape (B, P, 2) as (x, y), got {tuple(points.shape)}")
    if points.shape[0] != batch:
        raise ValueError(f"points: expected {batch} point sets (one per frame pair), got {points.shape[0]}")
    if not points.is_floating_point():
        points = points.float()
    return points


def _check_lk_parameters(win_size: int, levels: int, iterations: int, epsilon: float, min_eig: float) -> None:
    if not isinstance(win_size, int) or win_size < 3:
        raise ValueError(f"win_size: expected an int >= 3, got {win_size!r}")
    if not isinstance(levels, int) or levels < 0:
        raise ValueError(f"levels: expected an int >= 0 (pyramid levels above the original), got {levels!r}")
    if not isinstance(iterations, int) or iterations < 1:
        raise ValueError(f"iterations: expected an int >= 1, got {iterations!r}")
    if not epsilon >= 0:
        raise ValueError(f"epsilon: expected >= 0, got {epsilon!r}")
    if not min_eig >= 0:
        raise ValueError(f"min_eig_threshold: expected >= 0, got {min_eig!r}")


# ---------------------------------------------------------------------------------------- pyramids, gradients


def _reflect101_index(size: int, pad: int, device: torch.device) -> torch.Tensor:
    """Source index of each of ``size + 2 pad`` padded positions under reflect-101 (OpenCV's default border)."""
    index = torch.arange(-pad, size + pad, device=device)
    if size == 1:
        return torch.zeros_like(index)
    period = 2 * (size - 1)
    index = index.remainder(period)
    return torch.where(index >= size, period - index, index)


def _pad_reflect101(image: torch.Tensor, pad: int) -> torch.Tensor:
    """Reflect-101 padding of ``(B, C, H, W)`` by ``pad`` on each side (OpenCV's default border), any ``pad``."""
    if pad < min(image.shape[-2:]):
        return F.pad(image, (pad,) * 4, mode="reflect")  # torch's "reflect" is reflect-101
    rows = _reflect101_index(image.shape[-2], pad, image.device)
    cols = _reflect101_index(image.shape[-1], pad, image.device)
    return image.index_select(-2, rows).index_select(-1, cols)


def _binomial_decimate(padded: torch.Tensor, count: int, dim: int) -> torch.Tensor:
    """``[1 4 6 4 1]`` taps along ``dim`` (-1 or -2) of a 2-padded tensor, kept at every second position."""

    def tap(start: int) -> torch.Tensor:
        kept = slice(start, start + 2 * count - 1, 2)
        return padded[..., kept] if dim == -1 else padded[..., kept, :]

    return tap(0) + tap(4) + 4.0 * (tap(1) + tap(3)) + 6.0 * tap(2)


def opencv_pyramid(image: torch.Tensor, levels: int) -> list[torch.Tensor]:
    """OpenCV's ``buildPyramid`` / ``pyrDown`` in torch: 5x5 ``[1 4 6 4 1] / 16`` blur, every second pixel.

    Computed separably and only at the kept pixels (a few strided passes, several times faster here than a
    5x5 convolution, e.g. kornia's ``pyrdown``).

    Args:
        image: ``(B, C, H, W)`` float.
        levels: levels above the original (OpenCV's ``maxLevel``).

    Returns:
        ``levels + 1`` tensors, level ``l`` of side ``(side_{l-1} + 1) // 2`` (OpenCV rounds up), reflect-101
        borders; pixel ``i`` of level ``l`` sits at ``2^l i`` of the original.

    Example:
        >>> [tuple(level.shape[-2:]) for level in opencv_pyramid(torch.rand(1, 1, 15, 20), 2)]
        [(15, 20), (8, 10), (4, 5)]
    """
    pyramid = [image]
    for _ in range(levels):
        level = pyramid[-1]
        height, width = level.shape[-2:]
        rows = _binomial_decimate(_pad_reflect101(level, 2), (width + 1) // 2, -1)
        pyramid.append(_binomial_decimate(rows, (height + 1) // 2, -2) / 256.0)
    return pyramid


def scharr_gradient(image: torch.Tensor) -> torch.Tensor:
    """Unnormalised Scharr derivatives (OpenCV's ``calcSharrDeriv``): ``[3, 10, 3] x [-1, 0, 1]``, reflect-101.

    Args:
        image: ``(B, 1, H, W)`` float.

    Returns:
        ``(B, 2, H, W)``: channel 0 = d/dx, channel 1 = d/dy; a unit slope gives 32 (the kernel is not divided
        by its weight, as in OpenCV).

    Example:
        >>> ramp = torch.arange(5.0).repeat(1, 1, 5, 1)  # I = x
        >>> scharr_gradient(ramp)[0, :, 2, 2].tolist()
        [32.0, 0.0]
    """
    gradient = image.new_empty(image.shape[0], 2, *image.shape[-2:])
    _scharr_into(image, gradient[:, :1], gradient[:, 1:])
    return gradient


def _scharr_into(image: torch.Tensor, grad_x: torch.Tensor, grad_y: torch.Tensor) -> None:
    """:func:`scharr_gradient` of ``(B, 1, H, W)`` written into two ``(B, 1, H, W)`` tensors (views allowed)."""
    padded = _pad_reflect101(image, 1)
    diff_x = padded[..., 2:] - padded[..., :-2]
    torch.add(3.0 * (diff_x[..., :-2, :] + diff_x[..., 2:, :]), 10.0 * diff_x[..., 1:-1, :], out=grad_x)
    smooth_x = 3.0 * (padded[..., :-2] + padded[..., 2:]) + 10.0 * padded[..., 1:-1]
    torch.sub(smooth_x[..., 2:, :], smooth_x[..., :-2, :], out=grad_y)


def _padded_scharr(image: torch.Tensor, pad: int) -> torch.Tensor:
    """:func:`scharr_gradient` of ``(B, 1, H, W)``, zero-padded by ``pad``, channel-major: ``(2, B, H', W')``.

    Written straight into the padded buffer that :class:`_Windows` reads (no padding or transposing copy).
    """
    batch, _, height, width = image.shape
    padded = image.new_zeros(2, batch, 1, height + 2 * pad, width + 2 * pad)
    inner = padded[..., pad : pad + height, pad : pad + width]
    _scharr_into(image, inner[0], inner[1])
    return padded.view(2, batch, height + 2 * pad, width + 2 * pad)


def _level_count(height: int, width: int, levels: int, win_size: int, mode: PyramidMode) -> int:
    """OpenCV's rule: keep a level above the original only while both its sides exceed ``win_size``."""
    used = 0
    while used < levels:
        if mode == "opencv":
            height, width = (height + 1) // 2, (width + 1) // 2
        else:
            height, width = height // 2, width // 2
        if height <= win_size or width <= win_size:
            break
        used += 1
    return used


def _build_pyramids(
    prev: torch.Tensor, next: torch.Tensor, levels: int, mode: PyramidMode
) -> tuple[list[torch.Tensor], list[torch.Tensor]]:
    both = torch.cat([prev, next])
    if mode == "opencv":
        pyramid = opencv_pyramid(both, levels)
    elif mode == "kornia":
        pyramid = build_pyramid(both, levels + 1) if levels else [both]
    else:
        raise ValueError(f"pyramid: expected 'kornia' or 'opencv', got {mode!r}")
    batch = prev.shape[0]
    return [level[:batch] for level in pyramid], [level[batch:] for level in pyramid]


# ----------------------------------------------------------------------------------------------- the tracker


# points per chunk of the window passes: a chunk's raw blocks and interpolated windows (~6 kB a point in
# float32) stay in cache between the gather, the two lerp passes and the sum against the gradients, where
# the whole working set (several MB) would go through memory at every pass, about twice as slow here
_CHUNK = 512


class _Workspace:
    """Buffers reused by every level and Newton step of one tracking call.

    Large temporaries allocated afresh at every step cost about as much again as the arithmetic on them here
    (the allocator hands the memory back and the pages fault in anew); slices of these buffers do not. The
    raw blocks and next-frame windows are per chunk (:data:`_CHUNK`), the previous-frame windows per point.

    A window is stored row-major with the ``win + 1`` columns of the raw blocks (:meth:`_Windows.sample`):
    ``span = win * (win + 1)`` values, the last one never written, the last column of each row junk (zero in
    the gradients).
    """

    def __init__(self, count: int, win: int, like: torch.Tensor) -> None:
        side, span = win + 1, win * (win + 1)
        chunk = min(count, _CHUNK)
        self.raw = like.new_empty(chunk * side * side)
        self.along_x = like.new_empty(chunk * (side * side - 1))
        self.next = like.new_empty(chunk * span)  # next-frame windows of a chunk
        self.rows = torch.empty(count * side, dtype=torch.long, device=like.device)
        self.prev = like.new_empty(count * 3 * span)  # previous-frame windows: intensity, d/dx, d/dy
        self.gradient = [like.new_empty(count * 2 * span), like.new_empty(count * 2 * span)]  # ping-pong


def _chunks(count: int, side: int):
    """``(low, high, raw_rows)``: the points ``low:high`` of each chunk and their ``side`` rows each."""
    for low in range(0, count, _CHUNK):
        high = min(low + _CHUNK, count)
        yield low, high, slice(low * side, high * side)


class _Windows:
    """Bilinear ``win x win`` windows, per point, out of padded images.

    Each channel of the image comes padded by ``win`` (reflect-101 or zeros), channel-major, and is flattened; a
    window is gathered as ``win + 1`` rows of ``win + 1`` contiguous values through an overlapping strided view
    (one ``index_select`` of rows: faster than gathering single values), then
    interpolated by two ``lerp`` passes (x, then y): all the samples of a window share their weights.
    """

    def __init__(self, padded: torch.Tensor, win: int, workspace: _Workspace) -> None:
        """``padded``: ``(C, B, H + 2 win, W + 2 win)``, each channel of the image padded by ``win``."""
        pad = win
        height, width = padded.shape[-2] - 2 * pad, padded.shape[-1] - 2 * pad
        planes = padded.reshape(padded.shape[0], -1)  # (C, B * Hp * Wp)
        self.views = [plane.as_strided((plane.numel() - win, win + 1), (1, 1)) for plane in planes]
        self.win, self.workspace = win, workspace
        self.side, self.span = win + 1, win * (win + 1)
        self.length = self.span - 1  # values of a stored window that are written
        padded_width = width + 2 * pad
        self.plane_size = (height + 2 * pad) * padded_width
        self.origin = pad * padded_width + pad  # flat index of pixel (0, 0) in a padded frame
        # OpenCV's test on the integer top-left corner of a window: in [-win, side) on both axes
        self.low = padded.new_tensor([-win, -win])
        self.high = padded.new_tensor([width - 1, height - 1])
        self.padded_width = padded_width
        self.row_offsets = torch.arange(win + 1, device=padded.device) * padded_width

    def inside(self, corner: torch.Tensor) -> torch.Tensor:
        """Whether the integer top-left corners ``(N, 2)`` pass OpenCV's window test, ``(N,)`` bool."""
        return ((corner >= self.low) & (corner <= self.high)).all(-1)

    def base(self, batch_index: torch.Tensor) -> torch.Tensor:
        """Flat index of pixel (0, 0) of each point's frame, ``(N,)``."""
        return batch_index * self.plane_size + self.origin

    def clamp(self, corner: torch.Tensor) -> torch.Tensor:
        """Integer top-left corners ``(N, 2)`` clamped to OpenCV's window test (equal to them where it passes)."""
        return torch.clamp(corner, self.low, self.high)

    def rows(self, point_base: torch.Tensor, corner: torch.Tensor) -> torch.Tensor:
        """Row indices ``(N * (win + 1),)`` of the raw ``(win + 1)^2`` blocks at integer corners ``(N, 2)``.

        ``point_base`` is :meth:`base` of each point's frame; the corners must pass :meth:`inside`.
        """
        count = corner.shape[0]
        corner = corner.long()
        base = point_base + corner[:, 0] + corner[:, 1] * self.padded_width
        rows = self.workspace.rows[: count * self.side]
        torch.add(base.unsqueeze(1), self.row_offsets, out=rows.view(count, -1))
        return rows

    def sample(
        self, view: torch.Tensor, rows: torch.Tensor, frac: torch.Tensor, out: torch.Tensor, lerp: tuple[bool, bool]
    ) -> None:
        """One channel of one chunk: the raw blocks at ``rows``, interpolated into ``out`` ``(n, span)``.

        The windows keep the ``win + 1`` columns of the raw blocks, so that both ``lerp`` passes run over one
        contiguous stretch per point (a shift by one column is a shift by one value, by one row a shift by
        ``win + 1`` values; twice as fast as over ``win``-long rows, same values); the last column of each
        row mixes two rows (junk). An axis marked False in ``lerp`` is copied rather than interpolated.
        """
        side, count, length = self.side, frac.shape[0], self.length
        block = side * side
        raw = self.workspace.raw[: count * block].view(count * side, side)
        torch.index_select(view, 0, rows, out=raw)
        source = raw.view(count, block)
        if lerp[0]:
            along_x = self.workspace.along_x[: count * (block - 1)].view(count, block - 1)
            torch.lerp(source[:, :-1], source[:, 1:], frac[:, :1], out=along_x)
            source = along_x
        if lerp[1]:
            torch.lerp(source[:, :length], source[:, side : side + length], frac[:, 1:], out=out[:, :length])
        else:
            out[:, :length].copy_(source[:, :length])

    def mismatch(
        self,
        rows: torch.Tensor,
        frac: torch.Tensor,
        gradient: torch.Tensor,
        constant: torch.Tensor,
        out: torch.Tensor,
    ) -> None:
        """``out = sum J grad I - constant`` ``(N, 1, 2)`` over the windows ``J`` of channel 0 (:meth:`sample`).

        ``gradient`` ``(N, 2, length)`` (zero in the junk column), ``constant`` ``(N, 1, 2)``; each chunk's
        windows are summed while still in cache.
        """
        window = self.workspace.next
        for low, high, raw_rows in _chunks(frac.shape[0], self.side):
            sampled = window[: (high - low) * self.span].view(high - low, self.span)
            self.sample(self.views[0], rows[raw_rows], frac[low:high], sampled, (True, True))
            torch.baddbmm(
                constant[low:high], sampled[:, None, : self.length], gradient[low:high].transpose(1, 2),
                beta=-1.0, out=out[low:high],
            )  # fmt: skip


def _prev_windows(
    prev_image: _Windows, prev_gradient: _Windows, rows: torch.Tensor, frac: torch.Tensor, windows: torch.Tensor
) -> torch.Tensor:
    """Previous-frame windows into ``windows`` ``(N, 3, span)`` (intensity, d/dx, d/dy) and their products.

    Returns ``(N, 3, 2)``: row 0 ``sum I grad I``, rows 1-2 the spatial gradient matrix ``G``, each chunk
    summed while its windows are in cache. The gradients are zeroed in the junk column (:class:`_Workspace`),
    so that every sum over a window ignores it. An axis on which every fraction is zero (grid or corner
    points at the finest level) is copied rather than interpolated.
    """
    lerp = (bool(frac[:, 0].any()), bool(frac[:, 1].any()))
    win, length = prev_image.win, prev_image.length
    products = windows.new_empty(windows.shape[0], 3, 2)
    for low, high, raw_rows in _chunks(frac.shape[0], prev_image.side):
        part, part_rows, part_frac = windows[low:high], rows[raw_rows], frac[low:high]
        prev_image.sample(prev_image.views[0], part_rows, part_frac, part[:, 0], lerp)
        for channel, view in enumerate(prev_gradient.views, 1):
            prev_gradient.sample(view, part_rows, part_frac, part[:, channel], lerp)
        part[:, 1:].view(high - low, 2, win, win + 1)[..., win] = 0.0
        torch.bmm(part[..., :length], part[:, 1:, :length].transpose(1, 2), out=products[low:high])
    return products


# a working set is compacted once less than this fraction of it still moves (until then stopped points are
# frozen: their step is masked to zero)
_COMPACT_BELOW = 0.7


def _track_level(
    prev_image: _Windows,
    prev_gradient: _Windows,
    next_image: _Windows,
    batch_index: torch.Tensor,
    start: torch.Tensor,
    displacement: torch.Tensor,
    candidates: torch.Tensor,
    status: torch.Tensor | None,
    iterations: int,
    epsilon: float,
    min_eig_threshold: float,
) -> None:
    """One pyramid level, in place on ``displacement`` (and on ``status`` at the finest level, else None).

    The windows hold raw [0, 1] intensities and raw Scharr values; OpenCV's fixed-point scales enter only the
    min-eigenvalue and determinant tests and the step (module docstring).
    """
    workspace = prev_image.workspace
    win = prev_image.win
    span = win * (win + 1)  # a window as stored (:class:`_Workspace`); its last value is never written
    length = span - 1
    half = (win - 1) / 2.0
    prev_corner = start - half
    usable = candidates & prev_image.inside(prev_corner.floor())
    if status is not None:
        status &= usable
    index = usable.nonzero().squeeze(1)
    count = index.numel()
    if count == 0:
        return

    # previous-frame window: intensities, gradients, the spatial gradient matrix G and sum I * grad I
    top_left = prev_corner[index]
    whole = top_left.floor()
    rows = prev_image.rows(prev_image.base(batch_index[index]), whole)
    frac = top_left - whole
    windows = workspace.prev[: count * 3 * span].view(count, 3, span)
    products = _prev_windows(prev_image, prev_gradient, rows, frac, windows)
    windows = windows[..., :length]
    gradient = windows[:, 1:]  # (n, 2, length), zero in the junk column
    matrix = products[:, 1:]  # G, (n, 2, 2)
    a11, a12, a22 = matrix[:, 0, 0], matrix[:, 0, 1], matrix[:, 1, 1]
    det = a11 * a22 - a12 * a12
    min_eig = (a11 + a22 - torch.sqrt((a11 - a22) ** 2 + 4.0 * a12 * a12)) * (_GRADIENT_SCALE**2 / (2.0 * win * win))
    good = (min_eig >= min_eig_threshold) & (det * _GRADIENT_SCALE**4 >= _DET_EPSILON)  # NaN fails too
    if status is not None:
        status[index[~good]] = False
    keep = good.nonzero().squeeze(1)
    count = keep.numel()
    if count == 0:
        return
    constant = products[keep, :1]  # sum I grad I, (n, 1, 2)
    buffer = 0
    if count < good.numel():  # the common case, every point good, needs no copy
        target = workspace.gradient[buffer][: count * 2 * span].view(count, 2, span)[..., :length]
        gradient = torch.index_select(gradient, 0, keep, out=target)
        index, a11, a12, a22, det = index[keep], a11[keep], a12[keep], a22[keep], det[keep]
    # step = -G^-1 b = b1 * inverse[:, 0] + b2 * inverse[:, 1] with G^-1 = [[a22, -a12], [-a12, a11]] / det,
    # times OpenCV's scale ratio
    step_scale = _INTENSITY_SCALE / _GRADIENT_SCALE
    inverse = torch.stack([-a22, a12, a12, -a11], -1).view(-1, 2, 2) * (step_scale / det).view(-1, 1, 1)

    # Newton steps on a working set: stopped points are frozen (zero step) until the set is compacted. Most
    # steps run on a few hundred points or fewer, where a step costs per operation rather than per point: the
    # steps use few operations (a sum over a pair is an add of two columns, the window test one comparison
    # of the whole set unless a window leaves the image), none of them changing a value.
    result = prev_corner[index] + displacement[index]  # top-left of the next-frame window, per kept point
    corner = result.clone()
    work = torch.arange(count, device=index.device)
    point_base = next_image.base(batch_index[index])
    last_step = torch.zeros_like(corner)
    live = torch.ones(count, dtype=torch.bool, device=index.device)
    mismatch = constant.new_empty(count, 1, 2)  # b = sum (J - I) grad I per point
    eps2 = epsilon * epsilon
    for step in range(iterations):
        whole = corner.floor()
        clamped = next_image.clamp(whole)
        if not torch.equal(clamped, whole):  # a window leaves the padded image: that point stops (OpenCV)
            inside = (clamped == whole).all(-1)
            if status is not None:
                status[index[work[live & ~inside]]] = False
            live &= inside
        b = mismatch[:count]
        next_image.mismatch(next_image.rows(point_base, clamped), corner - whole, gradient, constant, b)
        product = b.transpose(1, 2) * inverse  # b_i inverse_ij, (m, 2, 2)
        delta = torch.where(live.unsqueeze(-1), product[:, 0] + product[:, 1], 0.0)
        corner += delta
        square = delta * delta
        stopped = square[:, 0] + square[:, 1] <= eps2
        if step > 0:
            oscillating = ((delta + last_step).abs() < _OSCILLATION).all(-1) & ~stopped
            if bool(oscillating.any()):
                corner -= torch.where(oscillating.unsqueeze(-1), 0.5 * delta, 0.0)
                stopped |= oscillating
        last_step = delta
        live &= ~stopped
        remaining = int(live.count_nonzero())
        if remaining == 0:
            break
        if remaining < _COMPACT_BELOW * count:
            result[work] = corner
            keep = live.nonzero().squeeze(1)
            count, buffer = remaining, 1 - buffer
            target = workspace.gradient[buffer][: count * 2 * span].view(count, 2, span)[..., :length]
            gradient = torch.index_select(gradient, 0, keep, out=target)
            work, corner, point_base, last_step = work[keep], corner[keep], point_base[keep], last_step[keep]
            constant, inverse, live = constant[keep], inverse[keep], live[keep]
    result[work] = corner
    displacement[index] = result - prev_corner[index]


def pyramidal_lucas_kanade(
    prev: torch.Tensor,
    next: torch.Tensor,
    points: torch.Tensor,
    win_size: int = 21,
    levels: int = 3,
    iterations: int = 30,
    epsilon: float = 0.01,
    min_eig_threshold: float = 1e-4,
    *,
    pyramid: PyramidMode = "opencv",
) -> tuple[torch.Tensor, torch.Tensor]:
    """Track points from ``prev`` into ``next`` with pyramidal Lucas-Kanade (Bouguet; OpenCV's semantics).

    Batched over frame pairs and points (windows gathered per point; the loops run over levels and Newton
    steps only, converged points leave the working set). Parameters mean what they mean for
    ``cv2.calcOpticalFlowPyrLK`` (``winSize``, ``maxLevel``, ``criteria`` COUNT+EPS, ``minEigThreshold``); the
    module docstring lists the conventions that make the two agree.

    Args:
        prev: ``(B, 1, H, W)`` grey frames in [0, 1] (float32 or float64; the computation follows the dtype).
        next: ``(B, 1, H, W)`` the following frames, same shape, dtype and device.
        points: ``(B, P, 2)`` (or ``(P, 2)`` for every pair) ``(x, y)`` pixel positions in ``prev``; NaN allowed.
        win_size: side of the square window centred on the point (>= 3).
        levels: pyramid levels above the original (3: four images); levels whose side would not exceed
            ``win_size`` are dropped, as in OpenCV.
        iterations: most Newton steps per level.
        epsilon: a point stops iterating once its squared step is ``<= epsilon^2``.
        min_eig_threshold: status False when the smallest eigenvalue of the spatial gradient matrix divided by
            ``win_size^2`` (OpenCV's gradient scale) is below this.
        pyramid: ``'opencv'`` (OpenCV's pyrDown rebuilt in torch, :func:`opencv_pyramid`) or ``'kornia'``
            (``build_pyramid``); the module docstring compares them.

    Returns:
        ``next_points`` ``(B, P, 2)`` (finite; where a point failed they are its last estimate, or the start
        point when there is none) and ``status`` ``(B, P)`` bool: False when the gradient matrix is too weak,
        a window leaves the (padded) image, the start or tracked point is outside ``[0, W-1] x [0, H-1]``, or
        a value is not finite.

    Example:
        >>> y, x = torch.meshgrid(torch.arange(64.0), torch.arange(64.0), indexing="ij")
        >>> frame = lambda shift: (0.5 + 0.25 * torch.sin((x - shift) / 4) * torch.cos(y / 5)).view(1, 1, 64, 64)
        >>> tracked, status = pyramidal_lucas_kanade(frame(0.0), frame(1.5), torch.tensor([[[32.0, 30.0]]]))
        >>> bool(status[0, 0]), round(float(tracked[0, 0, 0]), 1), round(float(tracked[0, 0, 1]), 1)
        (True, 33.5, 30.0)
    """
    _check_pair(prev, next)
    _check_lk_parameters(win_size, levels, iterations, epsilon, min_eig_threshold)
    batch, _, height, width = prev.shape
    points = _check_points(points, batch).to(device=prev.device, dtype=prev.dtype)
    count = points.shape[1]
    flat = points.reshape(-1, 2)
    finite = torch.isfinite(flat).all(-1)
    start = torch.where(finite.unsqueeze(-1), flat, torch.zeros_like(flat))
    x, y = start.unbind(-1)
    status = finite & (x >= 0) & (x <= width - 1) & (y >= 0) & (y <= height - 1)
    batch_index = torch.arange(batch, device=prev.device).repeat_interleave(count)

    used = _level_count(height, width, levels, win_size, pyramid)
    prev_pyramid, next_pyramid = _build_pyramids(prev, next, used, pyramid)
    sizes = [level.shape[-2:] for level in prev_pyramid]
    offset = 0.5 if pyramid == "kornia" else 0.0
    if pyramid == "kornia":
        scales = [start.new_tensor([size[1] / width, size[0] / height]) for size in sizes]
    else:  # OpenCV scales by exact powers of two whatever the rounding of odd sides
        scales = [start.new_tensor([0.5**level, 0.5**level]) for level in range(used + 1)]

    displacement = torch.zeros_like(start)
    candidates = status.clone()
    workspace = _Workspace(int(status.sum()), win_size, start)
    for level in range(used, -1, -1):
        if level < used:
            displacement *= scales[level] / scales[level + 1]
        # images with a reflect-101 border, the derivatives with a zero border, channel-major (_Windows)
        prev_image = _Windows(_pad_reflect101(prev_pyramid[level], win_size).transpose(0, 1), win_size, workspace)
        prev_gradient = _Windows(_padded_scharr(prev_pyramid[level], win_size), win_size, workspace)
        next_image = _Windows(_pad_reflect101(next_pyramid[level], win_size).transpose(0, 1), win_size, workspace)
        level_start = (start + offset) * scales[level] - offset
        _track_level(
            prev_image, prev_gradient, next_image, batch_index, level_start, displacement, candidates,
            status if level == 0 else None, iterations, epsilon, min_eig_threshold,
        )  # fmt: skip

    tracked = start + displacement
    ok = torch.isfinite(tracked).all(-1)
    tracked = torch.where(ok.unsqueeze(-1), tracked, start)
    tx, ty = tracked.unbind(-1)
    status &= ok & (tx >= 0) & (tx <= width - 1) & (ty >= 0) & (ty <= height - 1)
    return tracked.view(batch, count, 2), status.view(batch, count)


def _opencv_lucas_kanade(
    prev: torch.Tensor,
    next: torch.Tensor,
    points: torch.Tensor,
    win_size: int,
    levels: int,
    iterations: int,
    epsilon: float,
    min_eig_threshold: float,
) -> tuple[torch.Tensor, torch.Tensor]:
    import cv2

    batch, _, height, width = prev.shape

    def to_8bit(frames: torch.Tensor) -> np.ndarray:
        return (frames[:, 0].detach().cpu().double() * 255.0).round().clamp(0, 255).to(torch.uint8).numpy()

    prev8, next8 = to_8bit(prev), to_8bit(next)
    start = points.detach().cpu().double()
    finite = torch.isfinite(start).all(-1)
    start = torch.where(finite.unsqueeze(-1), start, torch.zeros_like(start))
    tracked = start.clone()
    status = torch.zeros(batch, points.shape[1], dtype=torch.bool)
    criteria = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, iterations, epsilon)
    for b in range(batch):
        if points.shape[1] == 0:
            break
        found, ok, _ = cv2.calcOpticalFlowPyrLK(
            prev8[b], next8[b], start[b].numpy().astype(np.float32).reshape(-1, 1, 2), None,
            winSize=(win_size, win_size), maxLevel=levels, criteria=criteria, flags=0,
            minEigThreshold=min_eig_threshold,
        )  # fmt: skip
        tracked[b] = torch.from_numpy(found.reshape(-1, 2).astype(np.float64))
        status[b] = torch.from_numpy(ok.reshape(-1).astype(bool))
    good = torch.isfinite(tracked).all(-1)
    tracked = torch.where(good.unsqueeze(-1), tracked, start)
    x, y = start.unbind(-1)
    tx, ty = tracked.unbind(-1)
    status &= finite & good & (x >= 0) & (x <= width - 1) & (y >= 0) & (y <= height - 1)
    status &= (tx >= 0) & (tx <= width - 1) & (ty >= 0) & (ty <= height - 1)
    return tracked.to(device=prev.device, dtype=prev.dtype), status.to(prev.device)


def track_points(
    prev: torch.Tensor,
    next: torch.Tensor,
    points: torch.Tensor,
    backend: Backend = "torch",
    **lk_kwargs,
) -> tuple[torch.Tensor, torch.Tensor]:
    """Pyramidal Lucas-Kanade through the chosen backend; same arguments, shapes and status rules for both.

    Args:
        prev: ``(B, 1, H, W)`` grey frames in [0, 1].
        next: ``(B, 1, H, W)`` the following frames.
        points: ``(B, P, 2)`` or ``(P, 2)`` ``(x, y)`` positions in ``prev``.
        backend: ``'torch'`` (:func:`pyramidal_lucas_kanade`, batched) or ``'opencv'``
            (``cv2.calcOpticalFlowPyrLK`` per frame pair on 8-bit copies of the frames, flags 0: the reference).
        **lk_kwargs: ``win_size``, ``levels``, ``iterations``, ``epsilon``, ``min_eig_threshold`` (and, for the
            torch backend only, ``pyramid``). OpenCV caps ``iterations`` at 100 and ``epsilon`` at 10; the
            torch backend does not.

    Returns:
        ``next_points`` ``(B, P, 2)`` and ``status`` ``(B, P)`` bool, dtype and device of ``prev``.

    Example:
        >>> frames = torch.rand(2, 1, 48, 48)  # a frame pair without motion: every point stays put
        >>> tracked, status = track_points(frames, frames, torch.tensor([[20.0, 24.0]]), backend="opencv")
        >>> tracked.tolist(), status.tolist()
        ([[[20.0, 24.0]], [[20.0, 24.0]]], [[True], [True]])
    """
    if backend == "torch":
        return pyramidal_lucas_kanade(prev, next, points, **lk_kwargs)
    if backend != "opencv":
        raise ValueError(f"backend: expected 'torch' or 'opencv', got {backend!r}")
    unknown = set(lk_kwargs) - {"win_size", "levels", "iterations", "epsilon", "min_eig_threshold"}
    if unknown:
        raise ValueError(f"unknown argument(s) for the opencv backend: {sorted(unknown)}")
    _check_pair(prev, next)
    settings = {"win_size": 21, "levels": 3, "iterations": 30, "epsilon": 0.01, "min_eig_threshold": 1e-4}
    settings.update(lk_kwargs)
    _check_lk_parameters(*settings.values())
    points = _check_points(points, prev.shape[0])
    return _opencv_lucas_kanade(prev, next, points, **settings)


class LucasKanade(FeatureModule):
    """Module form of :func:`track_points`: ``(prev, next, points) -> (next_points, status)``; its keyword
    settings and defaults are the function's."""

    function = staticmethod(track_points)
    inputs = 3


# ------------------------------------------------------------------------------------------------- the points


def grid_points(
    height: int, width: int, spacing: float = 8.0, margin: float = 0.0, *, device=None, dtype=torch.float32
) -> torch.Tensor:
    """A regular grid of ``(x, y)`` points, ``spacing`` pixels apart, at least ``margin`` from every border.

    Args:
        height: image height in pixels.
        width: image width in pixels.
        spacing: distance between neighbouring points (> 0).
        margin: the first point sits at ``(margin, margin)``; every point lies in
            ``[margin, side - 1 - margin]``.

    Returns:
        ``(P, 2)`` points in row-major order (x varies fastest).

    Example:
        >>> grid_points(5, 7, spacing=3, margin=1).tolist()
        [[1.0, 1.0], [4.0, 1.0]]
    """
    if height < 1 or width < 1:
        raise ValueError(f"height, width: expected >= 1, got {height}, {width}")
    if not spacing > 0:
        raise ValueError(f"spacing: expected > 0, got {spacing!r}")
    if not margin >= 0:
        raise ValueError(f"margin: expected >= 0, got {margin!r}")
    if margin > min(height, width) - 1 - margin:
        raise ValueError(f"margin {margin} leaves no point in a {height} x {width} image")
    xs = torch.arange(float(margin), width - 1 - margin + 1e-9, float(spacing), dtype=torch.float64)
    ys = torch.arange(float(margin), height - 1 - margin + 1e-9, float(spacing), dtype=torch.float64)
    grid_y, grid_x = torch.meshgrid(ys, xs, indexing="ij")
    return torch.stack([grid_x, grid_y], -1).reshape(-1, 2).to(device=device, dtype=dtype)


def _max_filter(images: torch.Tensor, size: int) -> torch.Tensor:
    """The maximum over each pixel's ``size x size`` neighbourhood of ``images`` ``(B, H, W)`` (outside counts
    as -inf): exactly ``max_pool2d(size, stride=1, padding=size // 2)``."""
    if images.device.type == "cpu" and images.dtype == torch.float32 and not images.requires_grad:
        # OpenCV's dilation is much faster than torch's max-pool on the CPU, and the same maximum
        kernel = np.ones((size, size), np.uint8)
        planes = images.contiguous().numpy()
        return torch.from_numpy(np.stack([
            cv2.dilate(plane, kernel, borderType=cv2.BORDER_CONSTANT, borderValue=-np.inf) for plane in planes
        ]))
    # a square max is a row max of column maxes: two 1-D pools cost 2k, not k^2, comparisons per pixel
    peak = F.max_pool2d(images.unsqueeze(1), (1, size), stride=1, padding=(0, size // 2))
    return F.max_pool2d(peak, (size, 1), stride=1, padding=(size // 2, 0)).squeeze(1)


def shi_tomasi_points(
    frames: torch.Tensor,
    max_points: int = 500,
    quality: float = 0.01,
    min_distance: int = 5,
    margin: int = 10,
) -> tuple[torch.Tensor, torch.Tensor]:
    """The strongest Shi-Tomasi corners of each frame (kornia's ``gftt_response``), a fixed number per frame.

    A pixel is a corner when its response is the maximum of its ``(2 min_distance - 1)^2`` neighbourhood (at
    least 3 x 3: max-pool non-maximum suppression, so that two corners are at least ``min_distance`` apart
    barring exact ties, as with OpenCV's greedy rule, though not the same set), at least ``quality`` times the
    frame's strongest response and above zero, and at least ``margin`` pixels from the border. The
    ``max_points`` strongest are kept; when a frame has fewer, the remaining slots hold the next best pixels
    (by response) with ``valid`` False. kornia's response (Sobel gradients, Gaussian window) is smoother than
    OpenCV's (3 x 3 box), so it finds fewer corners than ``cv2.goodFeaturesToTrack`` at the same ``quality``.

    Args:
        frames: ``(B, 1, H, W)`` grey frames in [0, 1].
        max_points: ``P``, points per frame (>= 1).
        quality: fraction of the strongest response a corner needs (OpenCV's ``qualityLevel``).
        min_distance: least distance between two corners, pixels (>= 0).
        margin: distance to the border a corner needs, pixels (>= 0).

    Returns:
        ``points`` ``(B, P, 2)`` as ``(x, y)`` at pixel centres, strongest first, and ``valid`` ``(B, P)`` bool.
        A flat frame has no valid point.

    Example:
        >>> frame = torch.zeros(1, 1, 32, 32); frame[..., 10:22, 10:22] = 1.0
        >>> points, valid = shi_tomasi_points(frame, max_points=6, min_distance=3, margin=2)
        >>> int(valid.sum()), sorted(points[0, :4].tolist())[0]
        (4, [10.0, 10.0])
    """
    _check_frames(frames, "frames")
    if not isinstance(max_points, int) or max_points < 1:
        raise ValueError(f"max_points: expected an int >= 1, got {max_points!r}")
    if not 0 <= quality <= 1:
        raise ValueError(f"quality: expected a fraction in [0, 1], got {quality!r}")
    if min_distance < 0 or margin < 0:
        raise ValueError(f"min_distance, margin: expected >= 0, got {min_distance}, {margin}")
    batch, _, height, width = frames.shape
    if max_points > height * width:
        raise ValueError(f"max_points: {max_points} exceeds the {height * width} pixels of a frame")
    response = gftt_response(frames)[:, 0]  # (B, H, W)
    size = 2 * max(int(min_distance) - 1, 1) + 1  # kept corners differ by >= min_distance on some axis
    peak = _max_filter(response, size)
    strongest = response.flatten(1).amax(-1).view(batch, 1, 1)
    keep = (response >= peak) & (response >= quality * strongest) & (response > 0)
    rows = torch.arange(height, device=frames.device).view(1, -1, 1)
    cols = torch.arange(width, device=frames.device).view(1, 1, -1)
    inside = (rows >= margin) & (rows <= height - 1 - margin) & (cols >= margin) & (cols <= width - 1 - margin)
    keep &= inside
    # rank kept corners above every other pixel, each group by response
    low = response.flatten(1).amin(-1).view(batch, 1, 1)
    key = torch.where(keep, response, response - (strongest - low) - 1.0)
    _, index = key.flatten(1).topk(max_points, dim=1)
    valid = keep.flatten(1).gather(1, index)
    points = torch.stack([index % width, index // width], -1).to(frames.dtype)
    return points, valid


# ------------------------------------------------------------------------------------------- the dense field


def _gaussian_kernel(sigma: float, dtype: torch.dtype, device: torch.device) -> torch.Tensor:
    radius = max(1, math.ceil(3.0 * sigma))
    offsets = torch.arange(-radius, radius + 1, dtype=dtype, device=device)
    return torch.exp(-0.5 * (offsets / sigma) ** 2).unsqueeze(0)  # peak 1, not normalised


def splat_flow(
    points: torch.Tensor,
    displacements: torch.Tensor,
    valid: torch.Tensor,
    size: tuple[int, int],
    sigma: float,
    min_weight: float = 0.1,
) -> torch.Tensor:
    """Dense motion by normalised convolution of sparse displacements (the "lighting" step of [Liu08]).

    ``field(p) = sum_i g_i(p) d_i / max(sum_i g_i(p), min_weight)`` with ``g_i(p) = exp(-|p - x_i|^2 / 2 sigma^2)``
    (peak 1): the weighted mean of the nearby displacements wherever the points' total weight reaches
    ``min_weight`` (a lone point: within ``sigma sqrt(2 ln(1 / min_weight))``, 2.15 sigma at 0.1), fading to zero
    like the Gaussian farther away; exactly zero farther than ``ceil(3 sigma) + 1`` pixels (the kernel's reach)
    from every valid point. Computed as a bilinear scatter of each point into the pixel grid followed by a
    separable Gaussian filter (zero border): cost ``O(B H W sigma)``, independent of ``P``. Linear, hence
    differentiable, in ``displacements``.

    Args:
        points: ``(B, P, 2)`` ``(x, y)`` positions of the displacements.
        displacements: ``(B, P, 2)`` ``(dx, dy)`` in pixels.
        valid: ``(B, P)`` bool; invalid points, points with non-finite values and points a pixel or more
            outside the image are ignored.
        size: ``(H, W)`` of the field.
        sigma: standard deviation of each spot in pixels (> 0).
        min_weight: weight floor of the normalisation (> 0).

    Returns:
        ``(B, 2, H, W)`` field, channel 0 = dx, channel 1 = dy; zeros where there are no valid points.

    Example:
        >>> field = splat_flow(torch.tensor([[[8.0, 8.0]]]), torch.tensor([[[1.0, -2.0]]]),
        ...                    torch.tensor([[True]]), (17, 17), sigma=2.0)
        >>> field[0, :, 8, 8].tolist(), field[0, :, 0, 0].abs().max().item() < 1e-3
        ([1.0, -2.0], True)
    """
    if points.dim() != 3 or points.shape[-1] != 2:
        raise ValueError(f"points: expected shape (B, P, 2), got {tuple(points.shape)}")
    if displacements.shape != points.shape:
        raise ValueError(f"displacements: expected shape {tuple(points.shape)}, got {tuple(displacements.shape)}")
    if valid.shape != points.shape[:2]:
        raise ValueError(f"valid: expected shape {tuple(points.shape[:2])}, got {tuple(valid.shape)}")
    height, width = (int(side) for side in size)
    if height < 1 or width < 1:
        raise ValueError(f"size: expected (H, W) >= 1, got {tuple(size)}")
    if not sigma > 0:
        raise ValueError(f"sigma: expected > 0, got {sigma!r}")
    if not min_weight > 0:
        raise ValueError(f"min_weight: expected > 0, got {min_weight!r}")
    dtype = displacements.dtype if displacements.is_floating_point() else torch.float32
    batch, count = points.shape[:2]
    device = displacements.device
    points = points.to(device=device, dtype=dtype)
    ok = valid.to(device).bool() & torch.isfinite(points).all(-1) & torch.isfinite(displacements).all(-1)
    x, y = points.unbind(-1)
    ok &= (x > -1) & (x < width) & (y > -1) & (y < height)
    safe_points = torch.where(ok.unsqueeze(-1), points, torch.zeros_like(points))
    safe_moves = torch.where(ok.unsqueeze(-1), displacements.to(dtype), torch.zeros_like(safe_points))

    corner = safe_points.floor()
    frac = safe_points - corner
    corner = corner.long()
    values = torch.cat([safe_moves, torch.ones_like(safe_moves[..., :1])], -1)  # (B, P, 3): dx, dy, 1
    accumulated = displacements.new_zeros(batch, height * width, 3, dtype=dtype)
    for dy in (0, 1):
        for dx in (0, 1):
            cx, cy = corner[..., 0] + dx, corner[..., 1] + dy
            weight = (frac[..., 0] if dx else 1 - frac[..., 0]) * (frac[..., 1] if dy else 1 - frac[..., 1])
            weight = weight * (ok & (cx >= 0) & (cx < width) & (cy >= 0) & (cy < height))
            flat = (cy.clamp(0, height - 1) * width + cx.clamp(0, width - 1)).unsqueeze(-1).expand(-1, -1, 3)
            accumulated = accumulated.scatter_add(1, flat, values * weight.unsqueeze(-1))
    grid = accumulated.transpose(1, 2).reshape(batch, 3, height, width)
    kernel = _gaussian_kernel(float(sigma), dtype, device)
    blurred = filter2d_separable(grid, kernel, kernel, border_type="constant")
    return blurred[:, :2] / blurred[:, 2:].clamp(min=min_weight)


class SplatFlow(FeatureModule):
    """Module form of :func:`splat_flow`: ``(points, displacements, valid, size) -> (B, 2, H, W)``; its
    keyword settings and defaults are the function's."""

    function = staticmethod(splat_flow)
    inputs = 4


def motion_field(
    prev: torch.Tensor,
    next: torch.Tensor,
    points: torch.Tensor | Literal["shi_tomasi", "grid"] = "shi_tomasi",
    backend: Backend = "torch",
    sigma: float = 8.0,
    min_weight: float = 0.1,
    max_points: int = 500,
    spacing: float = 8.0,
    margin: int = 10,
    splat_at: Literal["next", "prev"] = "next",
    **lk_kwargs,
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
    """Points, tracking and lighting in one call: the dense motion field ``M`` of PAPER.md section 2.

    Args:
        prev: ``(B, 1, H, W)`` grey frames ``I_{t-1}`` in [0, 1].
        next: ``(B, 1, H, W)`` grey frames ``I_t``.
        points: ``'shi_tomasi'`` (:func:`shi_tomasi_points` on ``prev``, ``max_points`` per frame), ``'grid'``
            (:func:`grid_points`, ``spacing`` apart) or a ``(B, P, 2)`` / ``(P, 2)`` tensor of ``(x, y)``.
        backend: ``'torch'`` or ``'opencv'`` (:func:`track_points`).
        sigma: spot standard deviation of :func:`splat_flow`, pixels.
        min_weight: weight floor of :func:`splat_flow`.
        max_points: points per frame for ``'shi_tomasi'``.
        spacing: grid spacing for ``'grid'``.
        margin: distance to the border for the generated points.
        splat_at: spots centred on the tracked positions in ``next`` (the field lives on ``I_t``, the frame
            whose saliency it feeds) or on the start positions in ``prev``.
        **lk_kwargs: passed to :func:`track_points` (``win_size``, ``levels``, ...).

    Returns:
        ``field`` ``(B, 2, H, W)``, ``points`` ``(B, P, 2)``, ``next_points`` ``(B, P, 2)``, ``status``
        ``(B, P)`` bool (False also for the padding slots of ``'shi_tomasi'``).

    Example:
        >>> frames = torch.rand(1, 1, 64, 64)
        >>> field, points, tracked, status = motion_field(frames, frames, points="grid", spacing=16)
        >>> field.shape, points.shape, bool(field.abs().max() < 0.05)
        (torch.Size([1, 2, 64, 64]), torch.Size([1, 9, 2]), True)
    """
    _check_pair(prev, next)
    batch, _, height, width = prev.shape
    if isinstance(points, str):
        if points == "shi_tomasi":
            points, valid = shi_tomasi_points(prev, max_points=max_points, margin=margin)
        elif points == "grid":
            grid = grid_points(height, width, spacing, margin, device=prev.device, dtype=prev.dtype)
            points = grid.unsqueeze(0).expand(batch, -1, -1)
            valid = torch.ones(points.shape[:2], dtype=torch.bool, device=prev.device)
        else:
            raise ValueError(f"points: expected 'shi_tomasi', 'grid' or a tensor, got {points!r}")
    else:
        points = _check_points(points, batch).to(device=prev.device, dtype=prev.dtype)
        valid = torch.ones(points.shape[:2], dtype=torch.bool, device=prev.device)
    if splat_at not in ("next", "prev"):
        raise ValueError(f"splat_at: expected 'next' or 'prev', got {splat_at!r}")
    next_points, status = track_points(prev, next, points, backend, **lk_kwargs)
    status = status & valid
    displacements = next_points - torch.nan_to_num(points)
    centers = next_points if splat_at == "next" else points
    field = splat_flow(centers, displacements, status, (height, width), sigma, min_weight)
    return field, points, next_points, status


class MotionField(FeatureModule):
    """Module form of :func:`motion_field`: ``(prev, next) -> (field, points, next_points, status)``; its
    keyword settings (``points`` included) and defaults are the function's."""

    function = staticmethod(motion_field)
    inputs = 2
