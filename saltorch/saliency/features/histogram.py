"""Center-surround histogram, the regional feature of [Liu07] (eq. 5 of PAPER.md), on any field.

For a centre ``p'`` and a rectangle ``R`` centred on it, ``R_S`` is the ring between ``R`` and ``R`` scaled by
sqrt(2) about the same centre (about the same area as ``R``). With ``R^i``, ``R_S^i`` the normalised histograms
of the field over the two regions,

    chi2(R, R_S) = 1/2 sum_i (R^i - R_S^i)^2 / (R^i + R_S^i)        (0 / 0 = 0)
    R*(p')       = the rectangle of largest chi2 among a set of sizes and aspect ratios
    f_h(p)       = sum over centres p' with p in R*(p') of w_pp' chi2(R*(p')),
    w_pp'        = exp(-0.5 ||p - p'||^2 / sigma_p'^2),  sigma_p'^2 = area(R*(p')) / 3.

The same operator takes the colour image (static feature, eq. 5) or the dense motion field ``(B, 2, H, W)``
of displacements in pixels (eq. 8); only ``value_range`` and ``bins`` change.

How it is made fast (PAPER.md: "integral histograms make each rectangle O(bins)"):

* the field is first resized (area interpolation) so its long side is ``working_side`` pixels;
* the field is quantised once, and an integral histogram (one integral image per bin) gives the histogram of
  any rectangle from four look-ups;
* centres lie on a regular grid of ``stride`` working pixels; the geometry (which rectangles fit around which
  centre, their corner indices) depends only on the working size and the options, so it is built once and
  cached; the bin counts of every (centre, rectangle) pair of every frame then come from one signed
  gather-and-sum over its corners (``embedding_bag``, which reads each corner's bins as one contiguous row);
* the accumulation is separable: the weight of centre ``p'`` at pixel ``p = (x, y)`` is a product of an
  x-factor and a y-factor (Gaussian times "inside R*" along each axis), so the dense (pixels x centres) sum is
  one batched matrix product ``(H x centres) @ (centres x W)``.

Rectangles are integer pixel rectangles with odd sides, so each is symmetric about its centre pixel. Only
rectangles whose surround lies inside the (working) image are used, as in [Liu07]; a centre where none fits
contributes nothing (no clamping, which would make border rings lopsided).
"""

from __future__ import annotations

import math
import numbers
from typing import Sequence, Union

import torch
import torch.nn.functional as F

from saltorch.saliency.features.integral import integral_image
from saltorch.saliency.features.utils import FeatureModule, cached_tensors, check_field, min_max_normalize, shrink_to_side

__all__ = [
    "DEFAULT_ASPECT_RATIOS",
    "DEFAULT_BINS",
    "DEFAULT_SIZES",
    "DEFAULT_STRIDE",
    "DEFAULT_WORKING_SIDE",
    "MAX_JOINT_BINS",
    "CenterSurroundHistogram",
    "ValueRange",
    "center_surround_histogram",
    "center_grid",
    "chi_square_distance",
    "integral_histogram",
    "quantize_field",
    "rectangle_shapes",
]

# [Liu07]: rectangle side 0.1 .. 0.7 of min(W, H), aspect ratios {0.5, 0.75, 1, 1.5, 2}
DEFAULT_SIZES = (0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7)
DEFAULT_ASPECT_RATIOS = (0.5, 0.75, 1.0, 1.5, 2.0)
# defaults chosen on benchmarks/center_surround_tradeoff.py (ECSSD max-F against ms per 320 x 240 frame)
DEFAULT_WORKING_SIDE = 64
DEFAULT_STRIDE = 2
DEFAULT_BINS = 4
# a joint histogram over more bins than this is refused: the integral histogram holds (H+1)(W+1) floats per
# bin, and most bins of a small rectangle are empty anyway
MAX_JOINT_BINS = 4096

ValueRange = Union[Sequence[float], Sequence[Sequence[float]], torch.Tensor]


def _value_range_table(value_range: ValueRange, channels: int) -> torch.Tensor:
    """``value_range`` as a float64 ``(C, 2)`` table of (low, high) per channel; ValueError if malformed."""
    try:
        table = torch.as_tensor(value_range, dtype=torch.float64).detach().cpu()
    except (TypeError, ValueError, RuntimeError) as error:
        raise ValueError(f"value_range: expected (low, high) or {channels} such pairs, got {value_range!r}") from error
    if table.shape == (2,):
        table = table.expand(channels, 2)
    if table.shape != (channels, 2):
        raise ValueError(
            f"value_range: expected (low, high) or ({channels}, 2) per-channel pairs for a {channels}-channel "
            f"field, got shape {tuple(table.shape)}"
        )
    if not torch.isfinite(table).all() or not (table[:, 1] > table[:, 0]).all():
        raise ValueError(f"value_range: every pair needs finite low < high, got {table.tolist()}")
    return table


def _check_bins(bins: int) -> None:
    if isinstance(bins, bool) or not isinstance(bins, numbers.Integral) or bins < 2:
        raise ValueError(f"bins: expected an integer >= 2 (bins per channel), got {bins!r}")


def _check_mode(mode: str) -> None:
    if mode not in ("joint", "per_channel"):
        raise ValueError(f"mode: expected 'joint' or 'per_channel', got {mode!r}")


def _check_joint_size(bins: int, channels: int, mode: str) -> None:
    if mode == "joint" and bins**channels > MAX_JOINT_BINS:
        raise ValueError(
            f"joint histogram of {channels} channels x {bins} bins = {bins ** channels} bins is more than "
            f"{MAX_JOINT_BINS}: use fewer bins or mode='per_channel'"
        )


def quantize_field(
    field: torch.Tensor, bins: int, value_range: ValueRange = (0.0, 1.0), mode: str = "joint"
) -> torch.Tensor:
    """Bin index of every pixel: ``bins`` equal bins per channel over ``value_range``.

    Values are clamped into ``value_range`` first (a value at ``high`` falls in the last bin), so out-of-range
    pixels land in the end bins. Channel ``c``'s index is ``floor((v - low_c) / (high_c - low_c) * bins)``.

    Args:
        field: ``(B, C, H, W)`` float.
        bins: bins per channel, >= 2.
        value_range: ``(low, high)`` for every channel, or ``C`` pairs ``((low_0, high_0), ...)``.
        mode: ``"joint"``: one index per pixel, ``sum_c index_c * bins ** (C - 1 - c)`` (channel 0 most
            significant), in ``[0, bins ** C)``; ``"per_channel"``: one index per channel, in ``[0, bins)``.

    Returns:
        ``(B, H, W)`` long for ``"joint"``, ``(B, C, H, W)`` long for ``"per_channel"``.

    Example:
        >>> field = torch.tensor([0.0, 0.3, 0.6, 1.0]).view(1, 1, 1, 4).expand(1, 2, 1, 4)
        >>> quantize_field(field, bins=2)
        tensor([[[0, 0, 3, 3]]])
        >>> quantize_field(field, bins=2, mode="per_channel")[0, :, 0]
        tensor([[0, 0, 1, 1],
                [0, 0, 1, 1]])
    """
    check_field(field)
    _check_bins(bins)
    _check_mode(mode)
    channels = field.shape[1]
    _check_joint_size(bins, channels, mode)
    return _quantize(field, bins, _value_range_table(value_range, channels), mode)


def _quantize(field: torch.Tensor, bins: int, table: torch.Tensor, mode: str) -> torch.Tensor:
    """:func:`quantize_field` on checked arguments, ``table`` the ``(C, 2)`` value ranges."""
    unit_range = bool((table[:, 0] == 0).all() and (table[:, 1] == 1).all())
    if unit_range and bins & (bins - 1) == 0 and field.dtype in (torch.float32, torch.float64):
        # over (0, 1) with a power of two of bins the scaling is exact in the field's own dtype, and so are the
        # joint indices as floats (under 2 ** 24): the same bins as below, for a fraction of the work (the
        # target map quantises every frame)
        indices = (field.detach().clamp(0, 1) * bins).floor_().clamp_(max=bins - 1)
        if mode == "per_channel":
            return indices.long()
        place_values = bins ** torch.arange(field.shape[1] - 1, -1, -1, device=field.device, dtype=field.dtype)
        return (indices * place_values.view(1, -1, 1, 1)).sum(dim=1).long()
    table = table.to(field.device)
    low, high = table[:, 0].view(1, -1, 1, 1), table[:, 1].view(1, -1, 1, 1)
    # float64 so a value on a bin edge (e.g. 0.5 of (0, 1) with 2 bins) lands where the formula says
    position = (field.detach().to(torch.float64).clamp(low, high) - low) / (high - low) * bins
    indices = position.floor().long().clamp_(0, bins - 1)
    if mode == "per_channel":
        return indices
    place_values = bins ** torch.arange(field.shape[1] - 1, -1, -1, device=field.device)
    return (indices * place_values.view(1, -1, 1, 1)).sum(dim=1)


def integral_histogram(indices: torch.Tensor, num_bins: int) -> torch.Tensor:
    """Zero-padded integral histogram: ``out[b, k, j, i]`` = number of pixels of bin ``k`` in ``[:j, :i]``.

    The count of bin ``k`` in rows ``[y0, y1)`` and columns ``[x0, x1)`` is then
    ``out[k, y1, x1] - out[k, y0, x1] - out[k, y1, x0] + out[k, y0, x0]``. Counts are float32 (exact integers
    up to 2 ** 24 pixels), accumulated by :func:`saltorch.saliency.features.integral.integral_image`.

    Args:
        indices: ``(B, H, W)`` long joint indices in ``[0, num_bins)``, or ``(B, C, H, W)`` long per-channel
            indices in ``[0, num_bins)``; the ``C`` marginal histograms are then concatenated, channel ``c``
            owning bins ``[c * num_bins, (c + 1) * num_bins)``.
        num_bins: bins (per channel for per-channel indices).

    Returns:
        ``(B, K, H + 1, W + 1)`` float32, ``K = num_bins`` (joint) or ``C * num_bins`` (per channel).

    Example:
        >>> indices = torch.tensor([[[0, 1], [1, 1]]])
        >>> integral_histogram(indices, 2)[0, :, 2, 2]  # whole image: one pixel of bin 0, three of bin 1
        tensor([1., 3.])
    """
    if not isinstance(indices, torch.Tensor) or indices.dtype != torch.long or indices.dim() not in (3, 4):
        got = f"{indices.dtype} {tuple(indices.shape)}" if isinstance(indices, torch.Tensor) else type(indices).__name__
        raise ValueError(f"indices: expected a long tensor (B, H, W) (joint) or (B, C, H, W) (per channel), got {got}")
    _check_bins(num_bins)
    if indices.numel() and (indices.min() < 0 or indices.max() >= num_bins):
        low, high = int(indices.min()), int(indices.max())
        raise ValueError(f"indices: expected values in [0, {num_bins}), got [{low}, {high}]")
    if indices.dim() == 4:
        offsets = torch.arange(indices.shape[1], device=indices.device).view(1, -1, 1, 1) * num_bins
        bin_ids, total_bins = indices + offsets, indices.shape[1] * num_bins
    else:
        bin_ids, total_bins = indices.unsqueeze(1), num_bins
    return _integral_of_bin_ids(bin_ids, total_bins)


def _integral_of_bin_ids(bin_ids: torch.Tensor, total_bins: int) -> torch.Tensor:
    """Integral histogram of ``bin_ids (B, J, H, W)`` (each pixel counted once in each of its J bins)."""
    batch, _, height, width = bin_ids.shape
    one_hot = torch.zeros(batch, total_bins, height * width, dtype=torch.float32, device=bin_ids.device)
    one_hot.scatter_(1, bin_ids.flatten(2), 1.0)
    return integral_image(one_hot.view(batch, total_bins, height, width), dtype=torch.float32)


def chi_square_distance(first: torch.Tensor, second: torch.Tensor, dim: int = -1) -> torch.Tensor:
    """``1/2 sum_i (a_i - b_i)^2 / (a_i + b_i)`` over ``dim`` for non-negative histograms, with ``0 / 0 = 0``.

    Args:
        first, second: broadcastable tensors of non-negative (normalised) histograms.
        dim: the bin dimension.

    Returns:
        The distance, ``dim`` removed; in [0, 1] for two histograms that each sum to 1.

    Example:
        >>> chi_square_distance(torch.tensor([1.0, 0.0, 0.0]), torch.tensor([0.5, 0.5, 0.0]))
        tensor(0.3333)
    """
    total = first + second
    difference = first - second
    # where a bin is empty in both, difference is 0 too, so any positive floor gives the 0 / 0 = 0 convention
    # (for exact zeros: normalise counts by division, not by a sum of +-1/area terms that leaves residues);
    # in place on the two temporaries: at 10^5-10^6 (pair, bin) terms, fresh buffers cost more than the maths
    difference.square_().div_(total.clamp_(min=1e-30))
    return 0.5 * difference.sum(dim=dim)


def _chi_square_in_place(first: torch.Tensor, second: torch.Tensor) -> torch.Tensor:
    """:func:`chi_square_distance` over the last dim that overwrites both inputs (no (pairs x bins) buffers).

    ``second`` becomes ``a + b`` and ``first`` becomes ``(a - b) / 2``, so the sum is
    ``1/2 sum (a - b)^2 / (a + b) = 2 sum ((a - b) / 2)^2 / (a + b)``; both steps are exact for ``a = b``.
    """
    total = second.add_(first)
    half_difference = first.sub_(total, alpha=0.5)
    half_difference.square_().div_(total.clamp_(min=1e-30))
    return 2.0 * half_difference.sum(dim=-1)


def _half_extent(length: float) -> int:
    """Half-width ``r`` of the odd integer side ``2 r + 1`` closest to ``length``, ``r >= 0``."""
    return max(0, math.floor((length - 1.0) / 2.0 + 0.5))


def rectangle_shapes(
    height: int, width: int, sizes: Sequence[float], aspect_ratios: Sequence[float]
) -> list[tuple[int, int, int, int]]:
    """The distinct centre rectangles and their surrounds, as half-extents ``(rx, ry, outer_rx, outer_ry)``.

    For each size fraction ``s`` (of ``min(height, width)``) and aspect ratio ``a`` (width / height), in that
    order, the rectangle has the area of an ``s min(H, W)`` square: sides ``L sqrt(a)`` by ``L / sqrt(a)``,
    rounded to the nearest odd integers ``2 rx + 1`` and ``2 ry + 1``. The surround's outer rectangle is the
    centre one scaled by sqrt(2), rounded to odd sides again, at least one pixel larger on every side (so the
    ring is never empty). Shapes that coincide after rounding are kept once, first occurrence first.

    Returns:
        A list of ``(rx, ry, outer_rx, outer_ry)``: the centre rectangle covers columns ``cx - rx .. cx + rx``
        and rows ``cy - ry .. cy + ry``; the outer one likewise with ``outer_rx``, ``outer_ry``.
    """
    side = min(height, width)
    shapes: list[tuple[int, int, int, int]] = []
    for size in sizes:
        for aspect in aspect_ratios:
            length = size * side
            rx, ry = _half_extent(length * math.sqrt(aspect)), _half_extent(length / math.sqrt(aspect))
            outer_rx = max(rx + 1, _half_extent(math.sqrt(2.0) * (2 * rx + 1)))
            outer_ry = max(ry + 1, _half_extent(math.sqrt(2.0) * (2 * ry + 1)))
            shape = (rx, ry, outer_rx, outer_ry)
            if shape not in shapes:
                shapes.append(shape)
    return shapes


def center_grid(length: int, stride: int) -> torch.Tensor:
    """Centre coordinates along one axis: every ``stride``-th pixel, the grid centred in ``[0, length)``."""
    start = ((length - 1) % stride) // 2
    return torch.arange(start, length, stride)


@cached_tensors(maxsize=32)
def _pair_geometry(
    height: int, width: int, stride: int, sizes: tuple[float, ...], aspect_ratios: tuple[float, ...]
) -> dict[str, torch.Tensor]:
    """Everything about the (centre, rectangle) pairs that depends only on the working size and options.

    Returns CPU tensors: ``centers_x (NX,)``, ``centers_y (NY,)``; ``half_x``, ``half_y`` ``(S,)`` (centre
    rectangles); ``pair_center``, ``pair_shape`` ``(P,)`` for the P pairs whose surround fits in the image
    (centre index ``iy * NX + ix``); and the look-ups that turn the integral histogram, flattened to rows
    ``j * (W + 1) + i``, into bin counts: ``bag_rows (12 P,)``, ``bag_signs (12 P,)``, ``bag_offsets (2 P,)``:
    bag ``k < P`` is pair ``k``'s centre rectangle (4 corners, +-1), bag ``P + k`` its ring (the outer
    rectangle's 4 corners and the centre one's, with opposite signs); ``area (2, P)`` float64 (centre
    rectangle, ring) turns the counts into histograms normalised to 1.
    """
    centers_x, centers_y = center_grid(width, stride), center_grid(height, stride)
    shapes = torch.tensor(rectangle_shapes(height, width, sizes, aspect_ratios), dtype=torch.long).view(-1, 4)
    grid_y, grid_x = torch.meshgrid(centers_y, centers_x, indexing="ij")
    cx, cy = grid_x.reshape(-1, 1), grid_y.reshape(-1, 1)  # (N, 1) against shapes (S,)
    rx, ry, outer_rx, outer_ry = shapes.unbind(dim=1)
    fits = (cx - outer_rx >= 0) & (cx + outer_rx <= width - 1) & (cy - outer_ry >= 0) & (cy + outer_ry <= height - 1)
    pair_center, pair_shape = fits.nonzero(as_tuple=True)
    cx, cy = cx[pair_center, 0], cy[pair_center, 0]
    cols = width + 1

    def box_corners(half_x: torch.Tensor, half_y: torch.Tensor) -> torch.Tensor:
        # pixels cx - r .. cx + r  <->  integral columns cx - r (exclusive start) and cx + r + 1
        left, right = cx - half_x, cx + half_x + 1
        top, bottom = cy - half_y, cy + half_y + 1
        return torch.stack([bottom * cols + right, top * cols + right, bottom * cols + left, top * cols + left], 1)

    signs = torch.tensor([1.0, -1.0, -1.0, 1.0], dtype=torch.float64)
    inner_rx, inner_ry = rx[pair_shape], ry[pair_shape]
    wide_rx, wide_ry = outer_rx[pair_shape], outer_ry[pair_shape]
    inner_area = ((2 * inner_rx + 1) * (2 * inner_ry + 1)).to(torch.float64).unsqueeze(1)
    ring_area = ((2 * wide_rx + 1) * (2 * wide_ry + 1)).to(torch.float64).unsqueeze(1) - inner_area
    inner_corners, outer_corners = box_corners(inner_rx, inner_ry), box_corners(wide_rx, wide_ry)
    num_pairs = pair_center.numel()
    bag_rows = torch.cat([inner_corners.reshape(-1), torch.cat([outer_corners, inner_corners], 1).reshape(-1)])
    bag_signs = torch.cat([signs.repeat(num_pairs), torch.cat([signs, -signs]).repeat(num_pairs)])
    bag_offsets = torch.cat([torch.arange(num_pairs) * 4, 4 * num_pairs + torch.arange(num_pairs) * 8])
    return {
        "centers_x": centers_x,
        "centers_y": centers_y,
        "half_x": rx,
        "half_y": ry,
        "pair_center": pair_center,
        "pair_shape": pair_shape,
        "bag_rows": bag_rows,
        "bag_signs": bag_signs,
        "area": torch.stack([inner_area[:, 0], ring_area[:, 0]]),
        "bag_offsets": bag_offsets,
    }


@cached_tensors(maxsize=32)
def _device_geometry(
    height: int,
    width: int,
    stride: int,
    sizes: tuple[float, ...],
    aspect_ratios: tuple[float, ...],
    batch: int,
    dtype: torch.dtype,
    device: torch.device,
) -> dict[str, torch.Tensor]:
    """:func:`_pair_geometry` made ready for ``batch`` frames on ``device`` in ``dtype`` (built once, cached).

    Adds ``batch_rows``, ``batch_offsets``, ``batch_signs`` (the embedding-bag look-ups of every frame: frame
    ``b`` reads integral rows ``b (H + 1) (W + 1) + ...``), ``pair_slot`` (``centre * S + shape``), and
    ``offset_x (1, W, N)``, ``offset_y (1, H, N)``: each pixel column / row minus each centre's coordinate.
    """
    base = _pair_geometry(height, width, stride, sizes, aspect_ratios)
    grid_points = (height + 1) * (width + 1)
    frame = torch.arange(batch).view(-1, 1)
    rows, offsets = base["bag_rows"], base["bag_offsets"]
    grid_y, grid_x = torch.meshgrid(base["centers_y"], base["centers_x"], indexing="ij")
    geometry = {
        "pair_center": base["pair_center"],
        "pair_slot": base["pair_center"] * base["half_x"].numel() + base["pair_shape"],
        "half_x": base["half_x"].to(dtype),
        "half_y": base["half_y"].to(dtype),
        "area": base["area"].to(dtype),
        "batch_rows": (rows.view(1, -1) + frame * grid_points).reshape(-1),
        "batch_offsets": (offsets.view(1, -1) + frame * rows.numel()).reshape(-1),
        "batch_signs": base["bag_signs"].to(dtype).repeat(batch),
        "offset_x": (torch.arange(width).view(-1, 1) - grid_x.reshape(1, -1)).to(dtype).unsqueeze(0),
        "offset_y": (torch.arange(height).view(-1, 1) - grid_y.reshape(1, -1)).to(dtype).unsqueeze(0),
    }
    return {key: value.to(device) for key, value in geometry.items()}


def center_surround_histogram(
    field: torch.Tensor,
    *,
    value_range: ValueRange = (0.0, 1.0),
    bins: int = DEFAULT_BINS,
    mode: str = "joint",
    sizes: Sequence[float] = DEFAULT_SIZES,
    aspect_ratios: Sequence[float] = DEFAULT_ASPECT_RATIOS,
    stride: int = DEFAULT_STRIDE,
    working_side: int | None = DEFAULT_WORKING_SIDE,
    normalize: bool = True,
) -> torch.Tensor:
    """Center-surround histogram map (eq. 5; eq. 8 on a motion field) of a field.

    Args:
        field: ``(B, C, H, W)`` float: a colour image (RGB in [0, 1], or Lab with a matching ``value_range``)
            or a motion field ``(B, 2, H, W)`` of displacements in pixels (e.g. ``value_range=(-8, 8)``).
        value_range: ``(low, high)`` for every channel, or ``C`` per-channel pairs; values outside are clamped
            into the end bins.
        bins: bins per channel, >= 2. ``"joint"`` uses ``bins ** C`` bins (at most 4096).
        mode: ``"joint"`` (one histogram over joint bins, as [Liu07]) or ``"per_channel"`` (the ``C`` marginal
            histograms, each normalised to 1, concatenated; chi2 is then in [0, C]).
        sizes: rectangle sizes as fractions of ``min(H, W)`` of the working image ([Liu07]: 0.1 .. 0.7).
        aspect_ratios: width / height ratios ([Liu07]: 0.5, 0.75, 1, 1.5, 2); each rectangle keeps the area of
            its size's square. See :func:`rectangle_shapes` for the rounding.
        stride: spacing of the centre grid in working pixels, >= 1.
        working_side: the long side, in pixels, the field is resized to (area interpolation) before anything
            else; ``None`` or a side at least the field's keeps the field's own size (no upsampling).
        normalize: min-max normalise each frame's map to [0, 1]. A field where no rectangle differs from its
            surround (e.g. a constant one), or too small for any surround to fit, gives an all-zero map.

    Returns:
        ``(B, 1, H, W)``, bilinearly resized back from the working resolution, in ``field``'s dtype (float16 /
        bfloat16 fields are computed in float32).

    Cost: the histograms of all P (centre, rectangle) pairs are held at once, about ``8 B P K`` bytes for K
    bins (defaults at 64 px: P ~ 7800, K = 64, 4 MB per frame); P grows as (working side / stride)^2, so
    ``working_side=None`` on a large frame with a small stride needs gigabytes.

    Example:
        >>> image = torch.full((1, 3, 48, 64), 0.2); image[:, 0, 16:32, 24:40] = 0.9
        >>> saliency = center_surround_histogram(image)
        >>> saliency.shape, float(saliency[0, 0, 24, 32]) > 0.5 > float(saliency[0, 0, 2, 2])
        (torch.Size([1, 1, 48, 64]), True)
    """
    check_field(field)
    _check_bins(bins)
    _check_mode(mode)
    if isinstance(stride, bool) or not isinstance(stride, numbers.Integral) or stride < 1:
        raise ValueError(f"stride: expected an integer >= 1, got {stride!r}")
    if working_side is not None and (
        isinstance(working_side, bool) or not isinstance(working_side, numbers.Integral) or working_side < 1
    ):
        raise ValueError(f"working_side: expected None or an integer >= 1, got {working_side!r}")
    stride, working_side = int(stride), None if working_side is None else int(working_side)  # cache keys
    sizes, aspect_ratios = tuple(float(s) for s in sizes), tuple(float(a) for a in aspect_ratios)
    if not sizes or not all(math.isfinite(s) and s > 0 for s in sizes):
        raise ValueError(f"sizes: expected positive fractions of min(H, W), got {sizes}")
    if not aspect_ratios or not all(math.isfinite(a) and a > 0 for a in aspect_ratios):
        raise ValueError(f"aspect_ratios: expected positive ratios, got {aspect_ratios}")
    batch, channels, height, width = field.shape
    _check_joint_size(bins, channels, mode)
    value_table = _value_range_table(value_range, channels)
    out_dtype = field.dtype
    compute_dtype = field.dtype if field.dtype in (torch.float32, torch.float64) else torch.float32
    if field.numel() == 0:
        return field.new_zeros(batch, 1, height, width)

    working = shrink_to_side(field.to(compute_dtype), working_side)
    work_height, work_width = working.shape[-2:]

    indices = _quantize(working, bins, value_table, mode)
    if mode == "per_channel":
        offsets = torch.arange(channels, device=field.device).view(1, -1, 1, 1) * bins
        bin_ids = indices + offsets  # (B, C, h, w): channel c owns bins [c bins, (c + 1) bins)
    else:
        bin_ids = indices.unsqueeze(1)  # (B, 1, h, w)
    # all bins, even empty ones: keeping only the bins the batch fills would be faster for 512 joint bins, but
    # would make a frame's chi2 sums (hence near-tie choices of R*) depend on the other frames of the batch
    integral = _integral_of_bin_ids(bin_ids, bins**channels if mode == "joint" else bins * channels)
    num_bins, grid_points = integral.shape[1], integral.shape[2] * integral.shape[3]
    # one contiguous row of bin counts per integral-grid point, frame after frame: (B (h+1) (w+1), K); the
    # gather below reads whole rows, and on a bins-major (strided) table it is several times slower
    integral_rows = integral.permute(0, 2, 3, 1).to(compute_dtype).contiguous().view(batch * grid_points, num_bins)

    geometry = _device_geometry(
        work_height, work_width, stride, sizes, aspect_ratios, batch, compute_dtype, field.device
    )
    num_pairs = geometry["pair_center"].numel()
    saliency = torch.zeros(batch, work_height, work_width, dtype=compute_dtype, device=field.device)
    if num_pairs:
        # the bin counts of every (centre, rectangle) pair of every frame in one signed gather-and-sum over
        # its corners; integer counts stay exact, so a bin empty in both regions is exactly 0 in both (weights
        # +-1 / area would leave rounding residues there, which chi2 divides by nearly nothing)
        histograms = F.embedding_bag(
            geometry["batch_rows"],
            integral_rows,
            geometry["batch_offsets"],
            mode="sum",
            per_sample_weights=geometry["batch_signs"],
        ).view(batch, 2, num_pairs, num_bins)
        # counts / area: every pixel falls in one bin (one per channel, per-channel mode), so this is the
        # histogram normalised to sum 1 (each marginal to 1), without summing the bins; a true division keeps
        # equal histograms exactly equal (a constant field gives chi2 = 0 exactly, hence an all-zero map)
        histograms.div_(geometry["area"].view(1, 2, num_pairs, 1))
        chi2 = _chi_square_in_place(histograms[:, 0], histograms[:, 1])  # (B, P)

        num_centers, num_shapes = geometry["offset_x"].shape[-1], geometry["half_x"].numel()
        # -1 marks the rectangles that do not fit: below any chi2, so never the maximum of a centre with a fit
        table = torch.full((batch, num_centers * num_shapes), -1.0, dtype=compute_dtype, device=field.device)
        table[:, geometry["pair_slot"]] = chi2
        best_chi2, best_shape = table.view(batch, num_centers, num_shapes).max(dim=-1)
        best_chi2 = best_chi2.clamp_(min=0.0)  # a centre with no fitting rectangle adds nothing

        half_x = geometry["half_x"][best_shape].unsqueeze(1)  # (B, 1, N)
        half_y = geometry["half_y"][best_shape].unsqueeze(1)
        # -1 / (2 sigma^2), sigma^2 = area(R*) / 3
        gaussian_scale = -1.5 / ((2 * half_x + 1) * (2 * half_y + 1))
        # w_pp' [p in R*(p')] = (x-factor) * (y-factor): the dense sum over centres is one matrix product
        weight_x = (geometry["offset_x"] ** 2 * gaussian_scale).exp_()  # (B, w, N)
        weight_x.masked_fill_(geometry["offset_x"].abs() > half_x, 0.0)
        weight_y = (geometry["offset_y"] ** 2 * gaussian_scale).exp_()  # (B, h, N)
        weight_y.masked_fill_(geometry["offset_y"].abs() > half_y, 0.0)
        weight_y.mul_(best_chi2.unsqueeze(1))
        saliency = torch.bmm(weight_y, weight_x.transpose(1, 2))  # (B, h, w)

    saliency = saliency.unsqueeze(1)
    if (work_height, work_width) != (height, width):
        saliency = F.interpolate(saliency, size=(height, width), mode="bilinear", align_corners=False)
    if normalize:
        saliency = min_max_normalize(saliency)
    return saliency.to(out_dtype)


class CenterSurroundHistogram(FeatureModule):
    """Module form of :func:`center_surround_histogram`: ``(B, C, H, W) -> (B, 1, H, W)``; its keyword
    settings and defaults are the function's.

    Example:
        >>> motion = torch.zeros(1, 2, 48, 64); motion[:, 0, 16:32, 24:40] = 3.0  # a block moving right
        >>> saliency = CenterSurroundHistogram(value_range=(-8.0, 8.0), bins=8)(motion)
        >>> saliency.shape, float(saliency[0, 0, 24, 32]) > 0.9, float(saliency[0, 0, 2, 2])
        (torch.Size([1, 1, 48, 64]), True, 0.0)
    """

    function = staticmethod(center_surround_histogram)
