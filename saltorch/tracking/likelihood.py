"""Box scores for every particle at once, from integral images (PAPER.md eqs. 3, 12-14, 16).

An integral image (:mod:`saltorch.saliency.features.integral`) turns the sum of a map over any box into four
look-ups, so N particles cost N * O(1) (the colour histograms N * O(bins)). One frame's integral images (of
F^2, of the edge map, of the quantised colours) are built once and shared by all particles:
:class:`BoxScorer` holds them and is the score function the particle filter takes.

Terms, for boxes ``(B, N, 4)`` as ``(x, y, w, h)`` (all ``(B, N)``):

* :func:`object_description` (eq. 12): the mean of F^2 over the box;
* :func:`spatial_coherence` (eq. 13): the mean edge strength over a ring on the box's border;
* :func:`temporal_coherence` (eq. 14): a cost, the box's displacement from the previous box plus the chi2
  distance of its colour histogram (:func:`box_histograms`) from the previous box's;
* :data:`PARTICLE_WEIGHTS` (eqs. 3, 16): the log-weight, ``a F + b Sc - Tc`` (default) or the paper's
  product ``log(F Sc exp(-Tc))``.

:class:`RegionScorer` builds a :class:`BoxScorer` on the part of the frame the particles cover (the same
scores, at a fraction of the cost).

Every term is differentiable in the boxes and in the maps. The colour histograms are differentiable in the
boxes; in the frame colours only with soft (linear) binning (``color_integral_histogram(..., soft=True)``,
``BoxScorer(soft_histograms=True)``): the default hard quantisation of colours into bins is not. The Canny
edge map is not differentiable either, use Sobel.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Callable
from typing import NamedTuple

import cv2
import kornia
import torch
import torch.nn.functional as F

from saltorch.config import LikelihoodConfig, check_section
from saltorch.saliency.features.histogram import chi_square_distance
from saltorch.saliency.features.integral import box_sum, integral_image
from saltorch.saliency.features.utils import check_field, min_max_normalize
from saltorch.tracking.cores import both
from saltorch.tracking.template import TemplateResponse, sample_response

__all__ = [
    "BAND_UNITS",
    "DISPLACEMENT_SCALES",
    "EDGE_METHODS",
    "OBJECT_SCORES",
    "PARTICLE_WEIGHTS",
    "BoxScorer",
    "RegionScorer",
    "ScoreTables",
    "band_boxes",
    "box_histograms",
    "box_sum",
    "color_integral_histogram",
    "compact_color_integral_histogram",
    "displacement",
    "edge_map",
    "fused_square_coefficients",
    "fused_square_integrals",
    "integral_image",
    "joint_color_bins",
    "likelihood_gains",
    "log_weights_exponential",
    "log_weights_product",
    "object_contrast",
    "object_description",
    "particle_log_likelihood",
    "particle_terms",
    "spatial_coherence",
    "temporal_coherence",
]

EDGE_METHODS = ("sobel", "canny")
BAND_UNITS = ("pixels", "fraction")
DISPLACEMENT_SCALES = ("box", "pixels")


def _check_boxes(boxes: torch.Tensor, batch: int, name: str = "boxes") -> None:
    if not isinstance(boxes, torch.Tensor) or boxes.dim() != 3 or boxes.shape[-1] != 4 or boxes.shape[0] != batch:
        got = tuple(boxes.shape) if isinstance(boxes, torch.Tensor) else type(boxes).__name__
        raise ValueError(f"{name}: expected (B={batch}, N, 4) as x, y, w, h, got {got}")


def _check_integral(integral: torch.Tensor, name: str, channels: int | None = None) -> None:
    if not isinstance(integral, torch.Tensor) or integral.dim() != 4 or min(integral.shape[-2:]) < 2:
        got = tuple(integral.shape) if isinstance(integral, torch.Tensor) else type(integral).__name__
        raise ValueError(f"{name}: expected (B, C, H + 1, W + 1) with H, W >= 1, got {got}")
    if channels is not None and integral.shape[1] != channels:
        raise ValueError(f"{name}: expected (B, {channels}, H + 1, W + 1), got {tuple(integral.shape)}")


def _check_number(value: float, name: str, low: float | None = None, low_inclusive: bool = True) -> float:
    if isinstance(value, bool) or not isinstance(value, numbers.Real) or value != value or abs(value) == float("inf"):
        raise ValueError(f"{name}: expected a finite number, got {value!r}")
    if low is not None and (value < low or (not low_inclusive and value == low)):
        raise ValueError(f"{name}: expected {'>=' if low_inclusive else '>'} {low}, got {value!r}")
    return float(value)


def _check_gain(value, name: str):
    """A gain: a finite number, or a 0-dim tensor (a learned gain, left unchecked: no host synchronisation)."""
    if isinstance(value, torch.Tensor) and value.dim() == 0:
        return value
    return _check_number(value, name)


def _nonzero(gain) -> bool:
    """A term is computed unless its gain is the number 0 (a learned, tensor gain is positive)."""
    return isinstance(gain, torch.Tensor) or gain != 0


def _check_choice(value: str, name: str, allowed: tuple[str, ...]) -> None:
    if value not in allowed:
        raise ValueError(f"{name}: expected one of {allowed}, got {value!r}")


# -- eq. 12 ------------------------------------------------------------------------------------------------
def object_description(squared_integral: torch.Tensor, boxes: torch.Tensor, min_area: float = 1.0,
                       weights: torch.Tensor | None = None) -> torch.Tensor:
    """Eq. 12: ``F(X) = 1 / (w h) * sum_{p in X} F(p)^2`` for every box.

    Args:
        squared_integral: ``(B, 1, H + 1, W + 1)``, the integral image of the squared fused map,
            ``integral_image(saliency ** 2)``: computed once per frame, shared by all particles. With
            ``weights``: ``(B, P, H + 1, W + 1)``, what F^2's is made of (:func:`fused_square_integrals`).
        boxes: ``(B, N, 4)`` particles.
        min_area: floor on ``w h`` so a degenerate box cannot divide by zero.
        weights: ``(B, P)`` (:func:`fused_square_coefficients`): F^2's integral is then their sum with these
            coefficients, and a gradient to the fusion weights needs no integral image of its own.

    Returns:
        ``(B, N)`` scores in [0, 1] for a map in [0, 1] (the part of a box outside the frame counts as not
        salient), in the integral's dtype.

    Example:
        >>> saliency = torch.zeros(1, 1, 8, 8); saliency[..., 2:4, 2:4] = 1.0
        >>> boxes = torch.tensor([[[2., 2., 2., 2.], [2., 2., 4., 4.]]])
        >>> object_description(integral_image(saliency ** 2), boxes)
        tensor([[1.0000, 0.2500]], dtype=torch.float64)
    """
    channels = 1 if weights is None else weights.shape[-1]
    if squared_integral.dim() != 4 or squared_integral.shape[1] != channels:
        raise ValueError(
            f"squared_integral: expected (B, {channels}, H + 1, W + 1), got {tuple(squared_integral.shape)}"
        )
    area = (boxes[..., 2] * boxes[..., 3]).to(squared_integral.dtype).clamp(min=min_area)
    sums = box_sum(squared_integral, boxes)
    if weights is None:
        return sums[..., 0] / area
    return torch.einsum("bnc,bc->bn", sums, weights.to(sums.dtype).expand(len(sums), -1)) / area


def object_contrast(squared_integral: torch.Tensor, boxes: torch.Tensor, min_area: float = 1.0,
                    weights: torch.Tensor | None = None) -> torch.Tensor:
    """Beyond the paper, a box score that does not reward shrinking: eq. 12's mean of F^2 in the box minus its
    mean over the ring of equal area around it (the box grown ``sqrt(2)`` times about its centre), ``(B, N)``.
    Eq. 12 gives a box inside a uniformly salient object as much as the box that fits it, and more once the map
    fades towards the object's border; here a box that shrinks onto the core finds the object's own pixels in
    its ring and loses, and a box larger than the object pays for the background it holds. The part of the ring
    outside the frame counts as not salient. Arguments as :func:`object_description`.

    Example:
        >>> saliency = torch.zeros(1, 1, 40, 40); saliency[..., 10:30, 10:30] = 1.0
        >>> boxes = torch.tensor([[[10.0, 10.0, 20.0, 20.0], [15.0, 15.0, 10.0, 10.0]]])  # the object, its core
        >>> object_description(integral_image(saliency ** 2), boxes).tolist()  # eq. 12: a tie
        [[1.0, 1.0]]
        >>> [round(v, 6) for v in object_contrast(integral_image(saliency ** 2), boxes)[0].tolist()]
        [1.0, 0.0]
    """
    inside = object_description(squared_integral, boxes, min_area, weights)
    both = object_description(squared_integral, _ring_outside(boxes), min_area, weights) * 2  # twice the area
    return 2 * inside - both


def _ring_outside(boxes: torch.Tensor) -> torch.Tensor:
    """``boxes`` ``(..., 4)`` grown ``sqrt(2)`` times about their centres: twice their area."""
    grown = boxes[..., 2:] * (math.sqrt(2.0) - 1) / 2
    return torch.cat([boxes[..., :2] - grown, boxes[..., 2:] + 2 * grown], dim=-1)


# what a score reads beyond its boxes: a region scorer crops the frame to hold it
object_contrast.reach = _ring_outside


OBJECT_SCORES: dict[str, Callable[..., torch.Tensor]] = {"mean": object_description, "contrast": object_contrast}
"""The box's saliency term of the particle score (``likelihood.object_score``): eq. 12, or its contrast with
the ring around the box. A score that reads outside its boxes says where as its ``reach`` attribute (boxes ->
the boxes it reads), so that :class:`RegionScorer` crops a region that holds them."""


def fused_square_integrals(maps: torch.Tensor) -> torch.Tensor:
    """What the integral image of the squared fused map is made of, for any fusion weights: ``(B, K (K + 1) / 2
    + K + 1, H + 1, W + 1)`` float64, the integral images of every product ``M_i M_j`` (``i <= j``, in row
    order) of ``maps`` ``(B, K, H, W)``, of every map, and of ones. No weight enters them, so a fit of the
    fusion weights builds them once per clip; :func:`fused_square_coefficients` combines them.

    Example:
        >>> from saltorch.saliency.fusion import fuse_maps
        >>> maps = torch.rand(2, 3, 6, 7, dtype=torch.float64); weights = torch.tensor([0.2, 0.5, 0.3])
        >>> combined = torch.einsum("bchw,bc->bhw", fused_square_integrals(maps),
        ...                         fused_square_coefficients(maps, weights))
        >>> torch.allclose(combined, integral_image(fuse_maps(maps, weights) ** 2)[:, 0])
        True
    """
    check_field(maps, "maps")
    count = maps.shape[1]
    maps = maps.to(torch.float64)
    products = [maps[:, i] * maps[:, j] for i in range(count) for j in range(i, count)]
    return integral_image(torch.cat([torch.stack(products, dim=1), maps, torch.ones_like(maps[:, :1])], dim=1))


def fused_square_coefficients(maps: torch.Tensor, weights: torch.Tensor, eps: float = 1e-12) -> torch.Tensor:
    """``(B, K (K + 1) / 2 + K + 1)``: the coefficients of :func:`fused_square_integrals` in the integral image
    of ``F^2``, ``F`` the fused map of :func:`~saltorch.saliency.fusion.fuse_maps` (``S = sum_k w_k M_k`` with the
    weights normalised, scaled to [0, 1] per frame by its minimum ``m`` and range ``r``):
    ``F^2 = (sum_(i<=j) c_ij M_i M_j - 2 m S + m^2) / r^2``, ``c_ii = w_i^2``, ``c_ij = 2 w_i w_j``. A frame
    whose S is flat (``r <= eps``) has ``F = 0``, as there. Differentiable in ``weights`` ``(K,)`` (``m`` and
    ``r`` through the pixels that are S's minimum and maximum); ``maps`` ``(B, K, H, W)`` are read, not
    differentiated."""
    count = maps.shape[1]
    weights = weights.to(torch.float64)
    weights = weights / weights.sum()
    flat = maps.detach().flatten(2)  # (B, K, H W)
    with torch.no_grad():  # where S is lowest and highest, found in the maps' dtype, as fuse_maps finds them
        fused = flat[:, 0] * weights[0].to(flat.dtype)
        for k in range(1, count):
            fused.add_(flat[:, k], alpha=float(weights[k]))
        lowest, highest = fused.argmin(dim=1), fused.argmax(dim=1)
    at_lowest = flat.gather(2, lowest.view(-1, 1, 1).expand(-1, count, 1))[..., 0].to(torch.float64)  # (B, K)
    at_highest = flat.gather(2, highest.view(-1, 1, 1).expand(-1, count, 1))[..., 0].to(torch.float64)
    low = at_lowest @ weights
    span = at_highest @ weights - low
    rows, columns = torch.triu_indices(count, count, device=weights.device)
    pairs = weights[rows] * weights[columns] * torch.where(rows == columns, 1.0, 2.0).to(weights)
    scale = torch.where(span > eps, 1 / span.clamp(min=eps) ** 2, torch.zeros_like(span))[:, None]
    coefficients = torch.cat([pairs.expand(len(low), -1), -2 * low[:, None] * weights, (low ** 2)[:, None]], dim=1)
    return coefficients * scale


# -- eq. 13 ------------------------------------------------------------------------------------------------
def edge_map(
    frames: torch.Tensor,
    method: str = "sobel",
    *,
    low_threshold: float = 0.1,
    high_threshold: float = 0.2,
    kernel_size: int = 5,
    sigma: float = 1.0,
    canny_output: str = "edges",
) -> torch.Tensor:
    """The edge map E of eq. 13, in [0, 1].

    Args:
        frames: ``(B, 3, H, W)`` RGB (or ``(B, 1, H, W)`` grey) in [0, 1]; RGB is turned to grey first.
        method: ``"sobel"``: the Sobel gradient magnitude (``kornia.filters.sobel``), min-max normalised per
            frame (a flat frame gives all zeros); differentiable. ``"canny"``: ``kornia.filters.canny``
            (Gaussian ``kernel_size``/``sigma``, hysteresis between ``low_threshold`` and
            ``high_threshold``); not differentiable.
        canny_output: for ``"canny"``: ``"edges"`` (default), the thin binary edges after non-maximum
            suppression and hysteresis, as 0. / 1.; ``"magnitude"``, its smoothed gradient magnitude,
            min-max normalised per frame.

    Returns:
        ``(B, 1, H, W)`` in [0, 1], ``frames``' dtype.

    Example:
        >>> frames = torch.zeros(1, 3, 16, 16); frames[..., 4:12, 4:12] = 1.0
        >>> edges = edge_map(frames)
        >>> edges.shape, float(edges[0, 0, 8, 4]) > 0.9, float(edges[0, 0, 8, 8])
        (torch.Size([1, 1, 16, 16]), True, 0.0)
    """
    check_field(frames, "frames")
    if frames.shape[1] not in (1, 3):
        raise ValueError(f"frames: expected (B, 3, H, W) RGB or (B, 1, H, W) grey, got {tuple(frames.shape)}")
    _check_choice(method, "method", EDGE_METHODS)
    _check_choice(canny_output, "canny_output", ("edges", "magnitude"))
    gray = kornia.color.rgb_to_grayscale(frames) if frames.shape[1] == 3 else frames
    if method == "sobel":
        return min_max_normalize(kornia.filters.sobel(gray))
    if isinstance(kernel_size, bool) or not isinstance(kernel_size, numbers.Integral) or kernel_size % 2 != 1:
        raise ValueError(f"kernel_size: expected an odd integer >= 1, got {kernel_size!r}")
    sigma = _check_number(sigma, "sigma", 0.0, low_inclusive=False)
    low = _check_number(low_threshold, "low_threshold", 0.0)
    high = _check_number(high_threshold, "high_threshold", 0.0)
    if low > high:
        raise ValueError(f"low_threshold: expected <= high_threshold ({high}), got {low}")
    magnitude, edges = kornia.filters.canny(gray, low, high, (kernel_size, kernel_size), (sigma, sigma))
    if canny_output == "edges":
        return (edges > 0).to(frames.dtype)
    return min_max_normalize(magnitude).to(frames.dtype)


def band_boxes(boxes: torch.Tensor, band: float = 2.0, band_unit: str = "pixels") -> tuple[torch.Tensor, torch.Tensor]:
    """The outer and inner boxes of the border band of eq. 13: each box grown and shrunk by ``d`` on each side.

    ``d = band`` pixels (``band_unit="pixels"``, the default) or ``d = band * min(w, h)``
    (``band_unit="fraction"``, ``band <= 0.5``); in pixels ``d`` is capped at ``min(w, h) / 2``, so the inner
    box never turns inside out (a box thinner than ``2 band`` has an empty inner box). Negative ``w, h`` count
    as 0. The band is the ring ``outer - inner``, ``2 d`` thick, centred on the box's border.

    Args:
        boxes: ``(..., 4)``.

    Returns:
        ``(outer, inner)``, each ``(..., 4)``.
    """
    x, y = boxes[..., 0], boxes[..., 1]
    w, h = boxes[..., 2].clamp(min=0), boxes[..., 3].clamp(min=0)
    short = torch.minimum(w, h)
    half = band * short if band_unit == "fraction" else torch.clamp(short * 0.5, max=band)
    outer = torch.stack([x - half, y - half, w + 2 * half, h + 2 * half], dim=-1)
    inner = torch.stack([x + half, y + half, w - 2 * half, h - 2 * half], dim=-1)
    return outer, inner


def _area_inside(boxes: torch.Tensor, height: int, width: int) -> torch.Tensor:
    """Area of each box ``(..., 4)`` inside the frame ``[0, width] x [0, height]``."""
    x0, y0 = boxes[..., 0], boxes[..., 1]
    x1, y1 = x0 + boxes[..., 2].clamp(min=0), y0 + boxes[..., 3].clamp(min=0)
    inside_w = (x1.clamp(0, width) - x0.clamp(0, width)).clamp(min=0)
    inside_h = (y1.clamp(0, height) - y0.clamp(0, height)).clamp(min=0)
    return inside_w * inside_h


def spatial_coherence(
    edge_integral: torch.Tensor,
    boxes: torch.Tensor,
    band: float = 2.0,
    band_unit: str = "pixels",
    inside_only: bool = False,
    min_area: float = 1.0,
) -> torch.Tensor:
    """Eq. 13 without its gain: ``Sc(X) = 1 / |band| * sum_{p in band(X)} E(p)``, the mean edge over the band.

    The band is the ring between the box shrunk and grown by ``d`` on each side (:func:`band_boxes`:
    ``d = band`` pixels by default), and its edge sum is ``box_sum(outer) - box_sum(inner)`` from the one
    integral image (continuous boxes: partial pixels count by the area covered). The gain ``alpha`` of
    ``lambda_S = alpha / |band|`` is the caller's (``b`` of :func:`log_weights_exponential`).

    Why pixels by default: a Sobel edge is a line about 2 pixels wide whatever the box's size; with a band
    that grows with the box (``"fraction"``), the mean over the band rewards shrinking the box until the
    object's edge reaches the band's outer rim (Sobel edges of a 40 px square: with ``d = 0.1 min(w, h)`` a
    35 px box scores highest); a band of fixed thickness bounds that bias by about ``d - 1`` pixels a side
    (``d = 2``: 38 px; ``d = 1``: 40 px, but a ring only as wide as the edge, so a narrower capture range).

    Out of the frame: the part of the band outside the frame has no edges. With ``inside_only=False``
    (default) it still counts in ``|band|``, so a box leaving the frame loses Sc as its visible border
    shrinks (like :func:`object_description`, where the outside counts as not salient): the score of a box
    that follows an object out of view falls, which is what the attention check looks for, and a box cannot
    score a high mean from a sliver of band left inside the frame. ``inside_only=True`` divides by the area
    of the band inside the frame instead (a box at the border is not penalised for the missing part).

    Args:
        edge_integral: ``(B, 1, H + 1, W + 1)``, ``integral_image(edge_map(frames))``, built once per frame.
        boxes: ``(B, N, 4)`` particles.
        band: ``d``: pixels (``band_unit="pixels"``, > 0) or a fraction of ``min(w, h)``
            (``band_unit="fraction"``, in (0, 0.5]).
        inside_only: normalise by the part of the band inside the frame (see above).
        min_area: floor on ``|band|`` (pixels): an empty band (a zero-size box, a box out of the frame with
            ``inside_only``) scores 0, not NaN.

    Returns:
        ``(B, N)`` in [0, 1] for an edge map in [0, 1], in the integral's dtype.

    Example:
        >>> edges = torch.zeros(1, 1, 12, 12); edges[..., 2:10, 2] = 1.0  # a vertical edge at x = 2
        >>> boxes = torch.tensor([[[2., 2., 8., 8.], [4., 2., 6., 8.]]])
        >>> spatial_coherence(integral_image(edges), boxes, band=1.0)  # 8 edge pixels / 64 band pixels
        tensor([[0.1250, 0.0000]], dtype=torch.float64)
    """
    _check_integral(edge_integral, "edge_integral", channels=1)
    _check_boxes(boxes, edge_integral.shape[0])
    _check_choice(band_unit, "band_unit", BAND_UNITS)
    band = _check_number(band, "band", 0.0, low_inclusive=False)
    if band_unit == "fraction" and band > 0.5:
        raise ValueError(f"band: expected a fraction of min(w, h) in (0, 0.5], got {band}")
    boxes = boxes.to(edge_integral.dtype)
    outer, inner = band_boxes(boxes, band, band_unit)
    sums = box_sum(edge_integral, torch.cat([outer, inner], dim=1))[..., 0]
    n = boxes.shape[1]
    ring = sums[:, :n] - sums[:, n:]
    if inside_only:
        height, width = edge_integral.shape[-2] - 1, edge_integral.shape[-1] - 1
        area = _area_inside(outer, height, width) - _area_inside(inner, height, width)
    else:
        area = outer[..., 2] * outer[..., 3] - inner[..., 2] * inner[..., 3]
    return ring.clamp(min=0) / area.clamp(min=min_area)


# -- colour histograms --------------------------------------------------------------------------------------
def color_integral_histogram(
    frames: torch.Tensor,
    bins: int = 4,
    stride: int = 2,
    value_range: tuple[float, float] = (0.0, 1.0),
    soft: bool = False,
) -> torch.Tensor:
    """Integral histogram of the joint colour bins of ``frames``, counted in ``stride x stride`` pixel blocks.

    Every pixel is quantised at full resolution (the joint bins of
    :func:`~saltorch.saliency.features.histogram.quantize_field`, ``bins ** C`` of them); the counts are then summed per
    block of ``stride x stride`` pixels (not the colours averaged first, which would invent colours at edges), so
    block ``(j, i)`` holds the full-resolution histogram of pixels ``[j s, (j + 1) s) x [i s, (i + 1) s)``.
    Boxes are looked up in block units (divide the coordinates by ``stride``, which :func:`box_histograms` does
    with ``stride=``): exact for boxes on the block grid, bilinear (partial blocks count by the area covered)
    elsewhere.

    Memory grows as ``bins ** 3 * H * W / stride ** 2``; the memory and time of each setting are in
    docs/settings.md (``benchmarks/likelihood_speed.py``). The two cumulative sums take about half of the time.

    Soft binning (``soft=True``): each channel's value is split linearly between its two nearest bin centres
    (``(k + 0.5) / bins`` of the range; below the first centre or above the last, all of it goes to that end
    bin), so a pixel spreads over ``2 ** C`` joint bins with the product of its per-channel shares. The counts
    are then piecewise linear, and differentiable, in the frame colours (kinks where a value crosses a bin
    centre); a colour on a bin centre counts wholly in that bin, as with hard bins. It costs ``2 ** C`` times
    the scattered values of the hard histogram.

    Args:
        frames: ``(B, C, H, W)`` colour in ``value_range`` (C = 3 for RGB).
        bins: bins per channel (joint: ``bins ** C`` bins in all, at most 4096).
        stride: block side in pixels, >= 1.
        value_range: ``(low, high)`` of every channel; values outside are clamped into the end bins.
        soft: linear binning (differentiable in ``frames``) instead of the hard bins of ``quantize_field``.

    Returns:
        ``(B, K, H' + 1, W' + 1)`` counts (in full-resolution pixels), ``K = bins ** C``,
        ``H' = ceil(H / stride)``, in ``torch.channels_last`` memory (the K counts of one grid point are
        contiguous, which is what the look-ups of :func:`box_histograms` read); float32 (soft: float64 for
        float64 frames, so gradcheck can run).

    Example:
        >>> frames = torch.zeros(1, 3, 4, 4); frames[..., :, 2:] = 1.0  # left half black, right half white
        >>> integral = color_integral_histogram(frames, bins=2, stride=2)
        >>> integral.shape, integral[0, [0, 7], -1, -1].tolist()
        (torch.Size([1, 8, 3, 3]), [8.0, 8.0])
    """
    low, high = _check_histogram_arguments(frames, bins, stride, value_range)
    batch, channels, height, width = frames.shape
    # quantize_field's bins (channel 0 most significant), in the frames' dtype rather than float64: much faster
    # at 320 x 240, and the same indices for power-of-two bins over (0, 1) (elsewhere a value within rounding
    # of a bin edge may land in the next bin)
    position = (frames - low) / (high - low)
    num_bins = bins**channels
    rows, cols = -(-height // stride), -(-width // stride)
    # one row of K counts per grid point, the zero first row and column included: (B, rows + 1, cols + 1, K)
    grid = _grid_offsets(height, width, stride, cols, num_bins, frames.device)
    if soft:
        return _soft_integral_histogram(position, bins, grid, (batch, rows + 1, cols + 1, num_bins))
    return _block_integral(_joint_bins(position, bins), grid, (batch, rows + 1, cols + 1, num_bins))


def joint_color_bins(frames: torch.Tensor, bins: int = 4, value_range: tuple[float, float] = (0.0, 1.0)) -> torch.Tensor:
    """``(B, H, W)`` long: each pixel's hard joint bin (channel 0 most significant, ``bins`` per channel over
    ``value_range``), as :func:`compact_color_integral_histogram` counts it: made once for a whole frame (ahead
    of its step), a region's are that frame's cropped, exactly.

    Example:
        >>> frames = torch.zeros(1, 3, 1, 2); frames[..., 1] = 1.0  # black, white
        >>> joint_color_bins(frames, bins=2).tolist()
        [[[0, 7]]]
    """
    low, high = _check_histogram_arguments(frames, bins, 1, value_range)
    return _joint_bins((frames - low) / (high - low), bins)


def compact_color_integral_histogram(
    frames: torch.Tensor, bins: int = 4, stride: int = 2, value_range: tuple[float, float] = (0.0, 1.0),
    indices: torch.Tensor | None = None,
) -> tuple[torch.Tensor, torch.Tensor]:
    """:func:`color_integral_histogram` (hard bins) over only the joint bins that occur in ``frames``.

    A region of a frame holds a fraction of the ``bins ** 3`` joint colours (a third to a half of 64 on the
    dev clips' search regions), and the table's cumulative sums are bound by its memory, so leaving out the
    bins no pixel falls in saves that share of the time. The counts of the bins kept are those of the full
    table, exactly; :func:`box_histograms` with ``bins=`` puts them back in place.

    Args:
        frames: ``(B, C, H, W)``; bins, stride, value_range: as :func:`color_integral_histogram`.
        indices: ``(B, H, W)`` the frames' :func:`joint_color_bins` where already made (not made again; the
            frames' colours are then not read, nor checked).

    Returns:
        ``(B, K', H' + 1, W' + 1)`` counts, channel ``k`` of joint bin ``present[k]``, and ``present`` ``(K',)``
        long, increasing: the joint bins some pixel of some frame falls in (the union over the batch).

    Example:
        >>> frames = torch.zeros(1, 3, 4, 4); frames[..., :, 2:] = 1.0  # black and white: 2 of 8 bins
        >>> integral, present = compact_color_integral_histogram(frames, bins=2, stride=2)
        >>> integral.shape, present.tolist(), integral[0, :, -1, -1].tolist()
        (torch.Size([1, 2, 3, 3]), [0, 7], [8.0, 8.0])
    """
    low, high = _check_histogram_arguments(frames, bins, stride, value_range, values=indices is None)
    batch, channels, height, width = frames.shape
    if indices is None:
        indices = _joint_bins((frames - low) / (high - low), bins)
    elif indices.shape != (batch, height, width) or indices.dtype != torch.long:
        raise ValueError(f"indices: expected (B={batch}, {height}, {width}) long, got {tuple(indices.shape)} {indices.dtype}")
    num_bins = bins**channels
    present = torch.bincount(indices.flatten(), minlength=num_bins).nonzero().squeeze(1)
    slot = torch.zeros(num_bins, dtype=torch.long, device=frames.device)
    slot[present] = torch.arange(len(present), device=frames.device)
    rows, cols = -(-height // stride), -(-width // stride)
    grid = _grid_offsets(height, width, stride, cols, len(present), frames.device)
    return _block_integral(slot[indices], grid, (batch, rows + 1, cols + 1, len(present))), present


def _check_histogram_arguments(frames: torch.Tensor, bins: int, stride: int,
                               value_range: tuple[float, float], values: bool = True) -> tuple[float, float]:
    """The checks of :func:`color_integral_histogram`'s arguments; returns ``value_range`` as numbers.
    ``values`` False: the frames' colours are not read (their bins are given), nor checked."""
    check_field(frames, "frames", values=values)
    if isinstance(stride, bool) or not isinstance(stride, numbers.Integral) or stride < 1:
        raise ValueError(f"stride: expected an integer >= 1, got {stride!r}")
    channels, height, width = frames.shape[1:]
    if height < 1 or width < 1:
        raise ValueError(f"frames: expected H, W >= 1, got {tuple(frames.shape)}")
    if isinstance(bins, bool) or not isinstance(bins, numbers.Integral) or bins < 2 or bins**channels > 4096:
        raise ValueError(f"bins: expected an integer >= 2 with bins ** C <= 4096 ({channels} channels), got {bins!r}")
    low, high = (_check_number(v, "value_range") for v in value_range)
    if not low < high:
        raise ValueError(f"value_range: expected (low, high) with low < high, got {value_range!r}")
    return low, high


_OPENCV_MAX_CHANNELS = 512  # CV_CN_MAX: the most channels an OpenCV image has


def _grid_offsets(height: int, width: int, stride: int, cols: int, num_bins: int, device) -> torch.Tensor:
    """``(H, W)``: each pixel's flat offset in a ``(rows + 1, cols + 1, num_bins)`` count table; pixel ``(y,
    x)`` counts at grid point ``(y // stride + 1, x // stride + 1)`` (the zero first row and column)."""
    grid_row = (torch.arange(height, device=device) // stride + 1) * ((cols + 1) * num_bins)
    grid_col = (torch.arange(width, device=device) // stride + 1) * num_bins
    return grid_row.view(-1, 1) + grid_col.view(1, -1)


def _joint_bins(position: torch.Tensor, bins: int) -> torch.Tensor:
    """``(B, H, W)`` long: quantize_field's joint bin (channel 0 most significant) of ``position`` ``(B, C, H,
    W)``, the colours scaled to [0, 1]."""
    # in floats, converted once: the per-channel floors and the joint index are exact integers (under 2 ** 24),
    # and float ops cost a fraction of long ones on a frame's pixels
    per_channel = (position.clamp(0, 1) * bins).floor_().clamp_(max=bins - 1)
    indices = per_channel[:, 0]
    for c in range(1, position.shape[1]):
        indices = indices * bins + per_channel[:, c]
    return indices.long()


def _block_integral(indices: torch.Tensor, grid: torch.Tensor, shape: tuple[int, int, int, int]) -> torch.Tensor:
    """The integral of the counts of ``indices`` ``(B, H, W)`` in a ``shape`` ``(B, rows + 1, cols + 1, K)``
    table (``grid``: :func:`_grid_offsets`), as ``(B, K, rows + 1, cols + 1)`` in channels_last memory."""
    batch = shape[0]
    counts = torch.zeros(shape, dtype=torch.float32, device=indices.device)
    flat = (indices + grid).view(batch, -1)
    counts.view(batch, -1).scatter_add_(1, flat, torch.ones_like(flat, dtype=torch.float32))
    # the counts are integers, and so is every partial sum (exact in float32 up to 2 ** 24 pixels): any order
    # of summing gives the same table, bit for bit
    if counts.device.type == "cpu" and shape[3] <= _OPENCV_MAX_CHANNELS:
        # OpenCV's integral image sums a row's K counts as one pixel's channels: about a quarter of the time of
        # torch's two running sums, whose scans along a row step K floats at a time. In two bands of rows, one
        # on a spare core: the lower band's integral plus the upper band's last row is the whole one's
        for table in counts:
            cells = table[1:, 1:]  # the zero first row and column are the integral's
            half = cells.shape[0] // 2
            upper, lower = both(lambda: _opencv_integral(cells[:half]), lambda: _opencv_integral(cells[half:]))
            table[: half + 1].copy_(upper.view_as(table[: half + 1]))
            torch.add(lower[1:].view_as(table[half + 1 :]), table[half], out=table[half + 1 :])
        return counts.permute(0, 3, 1, 2)
    # the running sums along each row, then down each column: each a pass over the whole table, made in halves
    # of the rows (then of the columns), one on a spare core
    rows, cols = shape[1], shape[2]
    both(lambda: counts[:, : rows // 2].cumsum_(dim=2), lambda: counts[:, rows // 2 :].cumsum_(dim=2))
    both(lambda: counts[:, :, : cols // 2].cumsum_(dim=1), lambda: counts[:, :, cols // 2 :].cumsum_(dim=1))
    return counts.permute(0, 3, 1, 2)


def _opencv_integral(cells: torch.Tensor) -> torch.Tensor:
    """``cv2.integral`` of ``cells`` ``(h, w, K)`` float32: ``(h + 1, w + 1[, K])`` float32, a zero first row
    and column."""
    return torch.from_numpy(cv2.integral(cells.numpy(), sdepth=cv2.CV_32F))


def _soft_integral_histogram(
    position: torch.Tensor, bins: int, grid: torch.Tensor, shape: tuple[int, int, int, int]
) -> torch.Tensor:
    """The soft-binned integral histogram of ``position`` ``(B, C, H, W)`` (colours scaled to [0, 1]).

    ``grid`` ``(H, W)`` is each pixel's flat offset in the ``shape`` ``(B, rows + 1, cols + 1, K)`` count
    table. Built out of place (scatter_add, cumsum), so autograd carries the shares back to the colours.
    """
    batch, channels = position.shape[:2]
    dtype = torch.float64 if position.dtype == torch.float64 else torch.float32
    # bin units from the first bin centre: bin k's centre sits at k; lower neighbour and the share of the upper
    centered = (position.to(dtype) * bins - 0.5).clamp(0, bins - 1)
    lower = centered.detach().floor().clamp(max=bins - 2).long()
    upper_share = centered - lower
    joint = torch.zeros_like(lower[:, :1])  # (B, 1, H, W): the joint index and share of each of the 2 ** C corners
    share = torch.ones_like(upper_share[:, :1])
    for c in range(channels):
        index_c = torch.cat([lower[:, c : c + 1], lower[:, c : c + 1] + 1], dim=1)  # (B, 2, H, W)
        share_c = torch.cat([1 - upper_share[:, c : c + 1], upper_share[:, c : c + 1]], dim=1)
        joint = (joint.unsqueeze(2) * bins + index_c.unsqueeze(1)).flatten(1, 2)
        share = (share.unsqueeze(2) * share_c.unsqueeze(1)).flatten(1, 2)
    flat = (joint + grid).reshape(batch, -1)
    counts = position.new_zeros(batch, shape[1] * shape[2] * shape[3], dtype=dtype)
    counts = counts.scatter_add(1, flat, share.reshape(batch, -1)).view(shape)
    return counts.cumsum(dim=2).cumsum(dim=1).permute(0, 3, 1, 2)


def _bilinear_taps(coord: torch.Tensor, size: int) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """The two grid neighbours of ``coord`` on ``[0, size - 1]`` and the fraction toward the second."""
    coord = coord.clamp(0, size - 1)
    low = coord.detach().floor().clamp(max=size - 2).long()
    return low, low + 1, coord - low


def box_histograms(
    histogram_integral: torch.Tensor,
    boxes: torch.Tensor,
    stride: float = 1.0,
    min_count: float = 1e-2,
    bins: torch.Tensor | None = None,
    num_bins: int | None = None,
) -> torch.Tensor:
    """Normalised colour histogram of every box, ``(B, N, K)``, from an integral histogram in O(K) per box.

    A continuous box's counts are its exact bilinear box sum (as :func:`box_sum`, partial pixels count by
    the area covered) for all K bins at once: 16 weighted look-ups of the K contiguous counts of a grid point
    (one ``embedding_bag``), so the integral is best in ``channels_last`` memory
    (:func:`color_integral_histogram` makes it so; any other layout is copied once per call). Negative
    rounding residues are clipped to 0; the part of a box outside the frame counts nothing.

    Args:
        histogram_integral: ``(B, K, H' + 1, W' + 1)`` bin counts (:func:`color_integral_histogram`, or
            :func:`~saltorch.saliency.features.histogram.integral_histogram` of joint indices).
        boxes: ``(B, N, 4)`` in frame pixels.
        stride: the integral's block side in frame pixels (boxes are divided by it).
        min_count: a box holding fewer counts (an empty, zero-size or out-of-frame box) gets the uniform
            histogram ``1 / K``: an empty box has no colours to compare, and this keeps every histogram a
            distribution (never NaN).
        bins: ``(K',)`` the joint bin of each of the integral's channels
            (:func:`compact_color_integral_histogram`), with ``num_bins`` the bins in all (K); the other bins
            count 0. ``None``: channel k is bin k.

    Returns:
        ``(B, N, K)``, each summing to 1, float32 (the integral's dtype). Differentiable in the boxes.

    Example:
        >>> frames = torch.zeros(1, 3, 4, 4); frames[..., :, 2:] = 1.0
        >>> integral = color_integral_histogram(frames, bins=2, stride=1)
        >>> box_histograms(integral, torch.tensor([[[1.0, 0.0, 2.0, 4.0]]]))[0, 0, [0, 7]].tolist()
        [0.5, 0.5]
    """
    _check_integral(histogram_integral, "histogram_integral")
    batch, channels, rows, cols = histogram_integral.shape
    _check_boxes(boxes, batch)
    if (bins is None) != (num_bins is None):
        raise ValueError("bins and num_bins: give both (a compact integral histogram) or neither")
    if bins is None:
        num_bins = channels
    elif bins.shape != (channels,) or num_bins < channels:
        raise ValueError(f"bins: expected ({channels},) joint bins of at most num_bins = {num_bins}, "
                         f"got {tuple(bins.shape)}")
    stride = _check_number(stride, "stride", 0.0, low_inclusive=False)
    n = boxes.shape[1]
    table = histogram_integral.permute(0, 2, 3, 1).contiguous().view(batch * rows * cols, channels)
    coords = boxes.to(torch.float64) / stride
    x0, y0 = coords[..., 0], coords[..., 1]
    x1, y1 = x0 + coords[..., 2].clamp(min=0), y0 + coords[..., 3].clamp(min=0)
    # columns and weights of the 4 x-taps (x1: +, x0: -) and the 4 y-taps (y1: +, y0: -), (B, N, 4) each
    l1, r1, f1 = _bilinear_taps(x1, cols)
    l0, r0, f0 = _bilinear_taps(x0, cols)
    t1, b1, g1 = _bilinear_taps(y1, rows)
    t0, b0, g0 = _bilinear_taps(y0, rows)
    col = torch.stack([l1, r1.clamp(max=cols - 1), l0, r0.clamp(max=cols - 1)], dim=-1)
    row = torch.stack([t1, b1.clamp(max=rows - 1), t0, b0.clamp(max=rows - 1)], dim=-1)
    col_weight = torch.stack([1 - f1, f1, f0 - 1, -f0], dim=-1)
    row_weight = torch.stack([1 - g1, g1, g0 - 1, -g0], dim=-1)
    base = (torch.arange(batch, device=boxes.device) * (rows * cols)).view(batch, 1, 1, 1)
    index = (base + row.unsqueeze(-1) * cols + col.unsqueeze(-2)).view(batch * n, 16)
    weight = (row_weight.unsqueeze(-1) * col_weight.unsqueeze(-2)).view(batch * n, 16).to(table.dtype)
    counts = F.embedding_bag(index, table, mode="sum", per_sample_weights=weight).view(batch, n, channels)
    if bins is not None:
        counts = counts.new_zeros(batch, n, num_bins).index_copy(2, bins, counts)
    counts = counts.clamp(min=0)
    total = counts.sum(dim=-1, keepdim=True)
    empty = total < min_count
    histograms = counts / total.clamp(min=min_count)
    return torch.where(empty, torch.full_like(histograms, 1.0 / num_bins), histograms)


# -- eq. 14 ------------------------------------------------------------------------------------------------
def displacement(
    boxes: torch.Tensor, previous_box: torch.Tensor, scale: str = "box", min_size: float = 1.0
) -> torch.Tensor:
    """``||X_t - X_{t-1}||`` of eq. 14 for every box: ``(B, N, 4), (B, 4) -> (B, N)``.

    The difference is taken on the state ``(x, y, w, h)`` as it is (PAPER.md's ``X``). ``scale="box"``
    (default) divides it by the previous box's ``(w, h, w, h)`` (floored at ``min_size``) first, so the
    norm is in box sizes (0.1: a tenth of the box), the same for a small and a large object, and ``beta1``
    is scale-free (the random walk of eq. 15 is scaled the same way); ``"pixels"``: the plain Euclidean
    norm in pixels. The gradient at zero displacement is 0.
    """
    _check_choice(scale, "scale", DISPLACEMENT_SCALES)
    if not isinstance(previous_box, torch.Tensor) or previous_box.dim() != 2 or previous_box.shape[-1] != 4:
        got = tuple(previous_box.shape) if isinstance(previous_box, torch.Tensor) else type(previous_box).__name__
        raise ValueError(f"previous_box: expected (B, 4) as x, y, w, h, got {got}")
    _check_boxes(boxes, previous_box.shape[0])
    previous = previous_box.to(boxes.dtype).unsqueeze(1)
    difference = boxes - previous
    if scale == "box":
        # (w, h, w, h) by slicing: a list index is a host tensor, copied to the device (a blocking copy on CUDA)
        difference = difference / previous[..., 2:4].tile(2).clamp(min=min_size)
    return torch.linalg.vector_norm(difference, dim=-1)


def temporal_coherence(
    boxes: torch.Tensor,
    previous_box: torch.Tensor,
    particle_histograms: torch.Tensor | None = None,
    previous_histogram: torch.Tensor | None = None,
    beta1: float = 1.0,
    beta2: float = 1.0,
    scale: str = "box",
    min_size: float = 1.0,
) -> torch.Tensor:
    """Eq. 14, a cost: ``Tc = beta1 ||X_t - X_{t-1}|| + beta2 chi2(h(X_t), h(X_{t-1}))``.

    Args:
        boxes: ``(B, N, 4)`` particles X_t.
        previous_box: ``(B, 4)`` X_{t-1}.
        particle_histograms: ``(B, N, K)`` normalised colour histograms of the particles on frame t
            (:func:`box_histograms`); ``None`` (with ``previous_histogram``) leaves the chi2 term out.
        previous_histogram: ``(B, K)`` the histogram of X_{t-1} (on frame t-1).
        beta1, beta2: the gains of the two terms.
        scale: the displacement's normalisation, see :func:`displacement` (``"box"``: in previous box sizes).

    Returns:
        ``(B, N)`` >= 0 (chi2 of two distributions is in [0, 1]), in the promoted dtype of the inputs.

    Example:
        >>> previous = torch.tensor([[10.0, 10.0, 20.0, 10.0]])
        >>> boxes = torch.tensor([[[10.0, 10.0, 20.0, 10.0], [16.0, 18.0, 20.0, 10.0]]])
        >>> temporal_coherence(boxes, previous, beta1=2.0)  # (6/20, 8/10): norm 0.854
        tensor([[0.0000, 1.7088]])
    """
    beta1, beta2 = _check_gain(beta1, "beta1"), _check_gain(beta2, "beta2")
    cost = beta1 * displacement(boxes, previous_box, scale, min_size)
    if (particle_histograms is None) != (previous_histogram is None):
        raise ValueError("particle_histograms and previous_histogram: give both (chi2 term) or neither")
    if particle_histograms is not None:
        batch, n = boxes.shape[:2]
        if particle_histograms.dim() != 3 or particle_histograms.shape[:2] != (batch, n):
            got = tuple(particle_histograms.shape)
            raise ValueError(f"particle_histograms: expected (B={batch}, N={n}, K), got {got}")
        if previous_histogram.shape != (batch, particle_histograms.shape[-1]):
            raise ValueError(
                f"previous_histogram: expected (B={batch}, K={particle_histograms.shape[-1]}), "
                f"got {tuple(previous_histogram.shape)}"
            )
        chi2 = chi_square_distance(particle_histograms, previous_histogram.unsqueeze(1).to(particle_histograms), dim=-1)
        cost = cost + beta2 * chi2
    return cost


# -- eqs. 3, 16 --------------------------------------------------------------------------------------------
def log_weights_exponential(
    object_score: torch.Tensor, spatial: torch.Tensor, temporal: torch.Tensor, a: float = 1.0, b: float = 1.0
) -> torch.Tensor:
    """Eq. 16 as we read it (default): ``log w = a F + b Sc - Tc``, all ``(B, N)``."""
    return a * object_score + b * spatial - temporal


def log_weights_product(
    object_score: torch.Tensor,
    spatial: torch.Tensor,
    temporal: torch.Tensor,
    a: float = 1.0,
    b: float = 1.0,
    eps: float = 1e-6,
) -> torch.Tensor:
    """The paper's product form, ``w = F^a Sc^b exp(-Tc)``: ``log w = a log F + b log Sc - Tc``.

    ``a = b = 1`` is the printed ``F * Sc * exp(-Tc)``; here the gains are exponents (they sharpen or flatten
    the weights). F and Sc are floored at ``eps`` first, so a box with no saliency or no edges gets a very low
    weight, not -inf (and no NaN after normalisation).
    """
    return a * object_score.clamp(min=eps).log() + b * spatial.clamp(min=eps).log() - temporal


ParticleWeights = Callable[..., torch.Tensor]
PARTICLE_WEIGHTS: dict[str, ParticleWeights] = {
    "exponential": log_weights_exponential,
    "product": log_weights_product,
}


# -- the particle log-likelihood (eqs. 3, 12-16): one function for the tracker and its differentiable twin --
class ScoreTables(NamedTuple):
    """The look-up tables a particle score reads, for B frames (all ``(B, C, H + 1, W + 1)``).

    ``object_integral``: the integral image of F^2 (eq. 12); ``edge_integral``: of the edge map (eq. 13),
    ``None`` leaves Sc out; ``histogram_integral``: the colour integral histogram of the frames (eq. 14,
    :func:`color_integral_histogram`), ``None`` leaves the chi2 out; ``template``: the object's correlation-filter
    response in the tables' pixels (:class:`~saltorch.tracking.template.TemplateResponse`, beyond the paper), ``None``
    leaves its term out; ``object_weights`` ``(B, P)``: ``object_integral`` holds the ``P`` integral images of
    :func:`fused_square_integrals` and F^2's is theirs with these coefficients (:func:`object_description`);
    ``histogram_bins`` ``(K',)``: ``histogram_integral`` is compact (:func:`compact_color_integral_histogram`),
    its channels these joint bins of the previous histogram's K.
    """

    object_integral: torch.Tensor
    edge_integral: torch.Tensor | None = None
    histogram_integral: torch.Tensor | None = None
    template: TemplateResponse | None = None
    object_weights: torch.Tensor | None = None
    histogram_bins: torch.Tensor | None = None


def likelihood_gains(settings) -> dict[str, float]:
    """``{"a", "b", "beta1", "beta2", "template"}`` of a ``likelihood`` config section (its object, spatial,
    displacement, histogram and template gains)."""
    return {
        "a": settings.object_gain,
        "b": settings.spatial_gain,
        "beta1": settings.displacement_gain,
        "beta2": settings.histogram_gain,
        "template": settings.template_gain,
    }


def particle_terms(
    tables: ScoreTables,
    particles: torch.Tensor,
    settings,
    previous_box: torch.Tensor | None = None,
    previous_histogram: torch.Tensor | None = None,
    gains: dict | None = None,
) -> dict[str, torch.Tensor]:
    """The terms of eqs. 12-14 for every particle: ``{"object": F, "spatial": Sc, "temporal": Tc}``, and beyond
    the paper ``"template"``: R, the correlation-filter response at the particle's centre.

    Args:
        tables: the frames' :class:`ScoreTables`.
        particles: ``(B, N, 4)`` boxes.
        settings: the ``likelihood`` section (:class:`~saltorch.config.LikelihoodConfig`): the band of
            eq. 13, the displacement's scale and the histogram stride.
        previous_box: ``(B, 4)`` float64 X_{t-1}; ``None`` leaves the displacement out.
        previous_histogram: ``(B, K)`` h(X_{t-1}); ``None`` leaves the chi2 out.
        gains: ``beta1``, ``beta2`` and ``template`` (numbers or 0-dim tensors; a missing one is 0); ``None``:
            the section's.

    Returns:
        each ``(B, N)`` in the object integral's dtype, 0 where left out: Sc without an edge table, Tc
        without a previous box or histogram, R without a template response, or where its gain is the number 0.
    """
    gains = likelihood_gains(settings) if gains is None else gains
    beta1, beta2 = gains["beta1"], gains["beta2"]
    object_score = OBJECT_SCORES[settings.object_score](tables.object_integral, particles,
                                                        weights=tables.object_weights)
    zeros = torch.zeros_like(object_score)
    spatial = zeros
    if tables.edge_integral is not None:
        spatial = spatial_coherence(tables.edge_integral, particles, settings.band, settings.band_unit,
                                    settings.inside_only)
    uses_histograms = previous_histogram is not None and tables.histogram_integral is not None and _nonzero(beta2)
    histograms = None
    if uses_histograms:
        bins = tables.histogram_bins
        histograms = box_histograms(tables.histogram_integral, particles, stride=settings.histogram_stride,
                                    bins=bins, num_bins=None if bins is None else previous_histogram.shape[-1])
    temporal = zeros
    if previous_box is not None and (_nonzero(beta1) or uses_histograms):
        temporal = temporal_coherence(
            particles.to(torch.float64),
            previous_box,
            histograms,
            previous_histogram if uses_histograms else None,
            beta1,
            beta2 if uses_histograms else 0.0,
            settings.displacement_scale,
        ).to(object_score.dtype)
    elif uses_histograms:  # colour term without a previous box
        chi2 = chi_square_distance(histograms, previous_histogram.unsqueeze(1).float())
        temporal = beta2 * chi2.to(object_score.dtype)
    template = zeros
    if tables.template is not None and _nonzero(gains.get("template", 0.0)):
        template = sample_response(tables.template, particles).to(object_score.dtype)
    return {"object": object_score, "spatial": spatial, "temporal": temporal, "template": template}


def particle_log_likelihood(
    tables: ScoreTables,
    particles: torch.Tensor,
    settings,
    previous_box: torch.Tensor | None = None,
    previous_histogram: torch.Tensor | None = None,
    gains: dict | None = None,
) -> torch.Tensor:
    """The log-weight of every particle (eqs. 3, 16): ``PARTICLE_WEIGHTS[settings.form](F, Sc, Tc, a, b)``
    of :func:`particle_terms`, ``(B, N)``. The one particle score: :class:`BoxScorer` (the tracker) and
    :class:`~saltorch.tracking.learning.LearnableTracker` (with tensor ``gains``) both call it, so a new term is
    written here once.

    Example:
        >>> from saltorch.config import LikelihoodConfig
        >>> saliency = torch.zeros(1, 1, 16, 16); saliency[..., 4:12, 4:12] = 1.0
        >>> tables = ScoreTables(integral_image(saliency ** 2))
        >>> boxes = torch.tensor([[[4.0, 4.0, 8.0, 8.0], [8.0, 8.0, 8.0, 8.0]]])
        >>> particle_log_likelihood(tables, boxes, LikelihoodConfig())  # a F, F = 1 and 1/4
        tensor([[40., 10.]], dtype=torch.float64)
    """
    gains = likelihood_gains(settings) if gains is None else gains
    terms = particle_terms(tables, particles, settings, previous_box, previous_histogram, gains)
    log_weights = PARTICLE_WEIGHTS[settings.form](terms["object"], terms["spatial"], terms["temporal"], gains["a"], gains["b"])
    if tables.template is not None and _nonzero(gains.get("template", 0.0)):
        # a likelihood factor exp(gain R) in either form: the log-weights add
        log_weights = log_weights + gains["template"] * terms["template"]
    return log_weights


# -- one frame's score function ----------------------------------------------------------------------------
class BoxScorer:
    """One frame's particle score: the tables built once, ``scorer(particles (B, N, 4)) -> (B, N)``, the
    :func:`particle_log_likelihood` of the ``likelihood`` section.

    F is eq. 12 on ``saliency``, Sc eq. 13 on the edges of ``frames``, Tc eq. 14 against ``previous_box`` /
    ``previous_histogram``. A term is left out (0, and its table not built) when its gain is 0 or what it
    compares with is not given: Sc when ``spatial_gain == 0``; the displacement when ``previous_box`` is None
    or ``displacement_gain == 0``; the chi2 when ``previous_histogram`` is None or ``histogram_gain == 0``.
    The colour integral histogram is otherwise built on the first :meth:`histograms` call (the tracker asks
    for the estimate's histogram, the next frame's ``previous_histogram``).

    Args:
        saliency: ``(B, 1, H, W)`` the fused map F_t.
        frames: ``(B, 3, H, W)`` RGB in [0, 1]: the edges and colour histograms come from it.
        config: the ``likelihood`` section (:class:`~saltorch.config.LikelihoodConfig`): form, gains, band,
            edges, histogram bins and stride; ``None``: the config's defaults.
        edges: ``(B, 1, H, W)`` an edge map to use instead of ``edge_map(frames, config.edges)``.
        previous_box: ``(B, 4)`` X_{t-1}; previous_histogram: ``(B, K)`` h(X_{t-1}).
        template: the object's correlation-filter response on these frames (beyond the paper; read where
            ``template_gain != 0``).
        joint_bins: ``(B, H, W)`` the frames' :func:`joint_color_bins` at ``histogram_bins`` where already made
            (hard histograms: the colour integral histogram does not make them again).

    Example:
        >>> frames = torch.zeros(1, 3, 32, 32); frames[:, 0, 8:24, 8:24] = 1.0
        >>> scorer = BoxScorer(frames[:, :1], frames, previous_box=torch.tensor([[8.0, 8.0, 16.0, 16.0]]))
        >>> scorer(torch.tensor([[[8.0, 8.0, 16.0, 16.0], [12.0, 12.0, 16.0, 16.0]]])).argmax().item()
        0
    """

    def __init__(
        self,
        saliency: torch.Tensor,
        frames: torch.Tensor | None = None,
        config=None,
        *,
        edges: torch.Tensor | None = None,
        previous_box: torch.Tensor | None = None,
        previous_histogram: torch.Tensor | None = None,
        template: TemplateResponse | None = None,
        joint_bins: torch.Tensor | None = None,
    ) -> None:
        self.config = check_section(LikelihoodConfig() if config is None else config, "likelihood")
        settings = self.config
        self.template = template
        self.joint_bins = joint_bins
        check_field(saliency, "saliency")
        if saliency.shape[1] != 1:
            raise ValueError(f"saliency: expected (B, 1, H, W), got {tuple(saliency.shape)}")
        batch, _, height, width = saliency.shape
        if frames is not None:
            check_field(frames, "frames")
            if frames.shape[0] != batch or frames.shape[-2:] != saliency.shape[-2:]:
                raise ValueError(f"frames: expected (B={batch}, 3, {height}, {width}), got {tuple(frames.shape)}")
        self.frames = frames
        if previous_box is not None:
            previous_box = torch.as_tensor(previous_box, dtype=torch.float64, device=saliency.device).reshape(batch, 4)
        self.previous_box = previous_box
        if previous_histogram is not None and (previous_histogram.dim() != 2 or previous_histogram.shape[0] != batch):
            raise ValueError(f"previous_histogram: expected (B={batch}, K), got {tuple(previous_histogram.shape)}")
        self.previous_histogram = previous_histogram

        self.object_integral = integral_image(saliency * saliency)
        self.edge_integral: torch.Tensor | None = None
        if settings.spatial_gain != 0:
            if edges is None:
                if frames is None:
                    raise ValueError("frames: needed for the edge map of eq. 13 (spatial_gain != 0) when edges is not given")
                edges = edge_map(frames, settings.edges)
            check_field(edges, "edges")
            if edges.shape != (batch, 1, height, width):
                raise ValueError(f"edges: expected (B={batch}, 1, {height}, {width}), got {tuple(edges.shape)}")
            self.edge_integral = integral_image(edges)
        self._histogram_integral: torch.Tensor | None = None
        self._histogram_bins: torch.Tensor | None = None  # the compact integral's bins (hard binning)
        if self.uses_histograms:
            bins = settings.histogram_bins
            if previous_histogram.shape[1] != bins ** (frames.shape[1] if frames is not None else 3):
                raise ValueError(
                    f"previous_histogram: expected K = histogram_bins ** 3 = {bins ** 3} bins, "
                    f"got {previous_histogram.shape[1]}"
                )
            self.histogram_integral  # noqa: B018 (build it now, with the other integral images)

    @property
    def uses_histograms(self) -> bool:
        return self.previous_histogram is not None and self.config.histogram_gain != 0

    @property
    def histogram_integral(self) -> torch.Tensor:
        """The colour integral histogram of ``frames`` (built on first use)."""
        if self._histogram_integral is None:
            if self.frames is None:
                raise ValueError("frames: needed for the colour histograms of eq. 14")
            settings = self.config
            if settings.soft_histograms:
                self._histogram_integral = color_integral_histogram(
                    self.frames, settings.histogram_bins, settings.histogram_stride, soft=True
                )
            else:
                self._histogram_integral, self._histogram_bins = compact_color_integral_histogram(
                    self.frames, settings.histogram_bins, settings.histogram_stride, indices=self.joint_bins
                )
        return self._histogram_integral

    @property
    def histogram_bins(self) -> torch.Tensor | None:
        """The joint bin of each of :attr:`histogram_integral`'s channels (:func:`box_histograms`' ``bins``);
        None: all the bins, in order (soft binning)."""
        self.histogram_integral  # noqa: B018 (they are known once it is built)
        return self._histogram_bins

    @property
    def tables(self) -> ScoreTables:
        """This frame's :class:`ScoreTables` (the colour table only where the score uses it)."""
        if not self.uses_histograms:
            return ScoreTables(self.object_integral, self.edge_integral, None, self.template)
        return ScoreTables(self.object_integral, self.edge_integral, self.histogram_integral, self.template,
                           histogram_bins=self.histogram_bins)

    def histograms(self, boxes: torch.Tensor) -> torch.Tensor:
        """Normalised colour histograms ``(B, N, K)`` of ``boxes`` ``(B, N, 4)`` on this frame."""
        bins = self.histogram_bins
        return box_histograms(self.histogram_integral, boxes, stride=self.config.histogram_stride, bins=bins,
                              num_bins=None if bins is None else self.config.histogram_bins ** self.frames.shape[1])

    def terms(self, particles: torch.Tensor) -> dict[str, torch.Tensor]:
        """``{"object": F, "spatial": Sc, "temporal": Tc}``, each ``(B, N)`` float64 (0 where left out)."""
        _check_boxes(particles, self.object_integral.shape[0], "particles")
        return particle_terms(self.tables, particles, self.config, self.previous_box, self.previous_histogram)

    def __call__(self, particles: torch.Tensor) -> torch.Tensor:
        _check_boxes(particles, self.object_integral.shape[0], "particles")
        return particle_log_likelihood(self.tables, particles, self.config, self.previous_box, self.previous_histogram)


class RegionScorer:
    """A :class:`BoxScorer` built on the part of the frame the boxes it scores cover.

    The particles of a filter cluster about its last box, so the integral images (F^2, edges, the colour
    integral histogram: most of a frame's scoring cost) are built on the bounding region of the first boxes
    asked for, grown by a margin (the border band of eq. 13 and the edge filter's reach), its corner on the
    histogram's block grid; boxes are shifted into it. Where the region meets the frame's edge it is the
    frame's edge, so every score equals the whole frame's up to float rounding. Boxes outside the region
    rebuild it around the union.

    The edge map is normalised over the whole frame, so it is computed on the frame and cropped.

    Args:
        saliency: ``(1, 1, H, W)``; frames: ``(1, 3, H, W)``.
        config: the ``likelihood`` section; ``None``: the config's defaults.
        previous_box: ``(4,)`` or None; previous_histogram: ``(1, K)`` or None (:class:`BoxScorer`).
        edges: ``(1, 1, H, W)`` the frame's edge map (computed here when the score has a spatial term and
            none is given).
        template: the object's correlation-filter response in frame pixels, or None.
        joint_bins: ``(1, H, W)`` the frame's :func:`joint_color_bins` at ``histogram_bins`` where already
            made (the frame read ahead); the region's are cropped from them.
    """

    def __init__(self, saliency: torch.Tensor, frames: torch.Tensor, config=None, previous_box: torch.Tensor | None = None,
                 previous_histogram: torch.Tensor | None = None, edges: torch.Tensor | None = None,
                 template: TemplateResponse | None = None, joint_bins: torch.Tensor | None = None) -> None:
        self.config = check_section(LikelihoodConfig() if config is None else config, "likelihood")
        settings = self.config
        if edges is None and settings.spatial_gain != 0:
            edges = edge_map(frames, settings.edges)
        self.saliency, self.frames, self.previous_box = saliency, frames, previous_box
        self.previous_histogram, self.edges, self.template = previous_histogram, edges, template
        self.joint_bins = joint_bins
        # the band reaches band px outside a box (a fraction of its side: at most half of it), the edge
        # filter (Sobel 3x3, Canny's 5x5 blur and 3x3 gradient) 3 px further
        band = settings.band if settings.band_unit == "pixels" else settings.band * 0.5 * max(saliency.shape[-2:])
        self.margin, self.stride = band + 4.0, settings.histogram_stride
        self._region: tuple[int, int, int, int] | None = None
        self._scorer: BoxScorer | None = None
        self._offset: torch.Tensor | None = None

    def _covering(self, boxes: torch.Tensor) -> tuple[int, int, int, int]:
        height, width = self.saliency.shape[-2:]
        flat = boxes.detach().reshape(-1, 4)
        reach = getattr(OBJECT_SCORES[self.config.object_score], "reach", None)
        if reach is not None:  # the score reads around each box too (the contrast's ring)
            flat = reach(flat)
        x0 = float((flat[:, 0]).min()) - self.margin
        y0 = float((flat[:, 1]).min()) - self.margin
        x1 = float((flat[:, 0] + flat[:, 2]).max()) + self.margin
        y1 = float((flat[:, 1] + flat[:, 3]).max()) + self.margin
        left = max(0, int(math.floor(x0 / self.stride)) * self.stride)
        top = max(0, int(math.floor(y0 / self.stride)) * self.stride)
        right, bottom = min(width, int(math.ceil(x1))), min(height, int(math.ceil(y1)))
        return left, top, max(right, left + 1), max(bottom, top + 1)

    def _ready(self, boxes: torch.Tensor) -> None:
        wanted = self._covering(boxes)
        if self._region is not None:
            left, top, right, bottom = self._region
            if wanted[0] >= left and wanted[1] >= top and wanted[2] <= right and wanted[3] <= bottom:
                return
            wanted = (min(wanted[0], left), min(wanted[1], top), max(wanted[2], right), max(wanted[3], bottom))
        left, top, right, bottom = wanted
        self._region = wanted
        self._offset = torch.tensor([left, top, 0.0, 0.0], device=self.saliency.device)
        previous = None if self.previous_box is None else self.previous_box - self._offset.to(self.previous_box)
        crop = (..., slice(top, bottom), slice(left, right))
        edges = None if self.edges is None else self.edges[crop]
        joint_bins = None if self.joint_bins is None else self.joint_bins[crop]
        self._scorer = BoxScorer(self.saliency[crop], self.frames[crop], self.config, edges=edges,
                                 previous_box=None if previous is None else previous.view(1, 4),
                                 previous_histogram=self.previous_histogram,
                                 template=None if self.template is None else self.template.shifted(self._offset[:2]),
                                 joint_bins=joint_bins)

    def _shift(self, boxes: torch.Tensor) -> torch.Tensor:
        return boxes - self._offset.to(boxes)

    def __call__(self, particles: torch.Tensor) -> torch.Tensor:
        self._ready(particles)
        return self._scorer(self._shift(particles))

    def histograms(self, boxes: torch.Tensor) -> torch.Tensor:
        self._ready(boxes)
        return self._scorer.histograms(self._shift(boxes))

    def object_scores(self, boxes: torch.Tensor) -> torch.Tensor:
        """F (eq. 12) of ``boxes`` ``(1, N, 4)``."""
        self._ready(boxes)
        return object_description(self._scorer.object_integral, self._shift(boxes))
