"""Spatial distribution of colours (or motion vectors), the global feature (eq. 6 and eq. 9 of PAPER.md).

A colour spread over the whole image is background; a colour that stays in one compact place is salient.
Two ways to group pixels into "colours":

* :func:`color_spatial_distribution`, the paper's contribution (eq. 6): graph segmentation (per RGB channel,
  merged), each segment painted with its mean colour, the mean colours quantised to a palette (an indexed
  image), and each palette colour scored by its spatial spread. Not differentiable (the segmentation is
  discrete).
* :func:`gmm_spatial_distribution`, [Liu07]'s original and the motion feature of eq. (9): a Gaussian mixture
  over the field's values, fitted by a batched EM in torch; soft assignments ``p(c | I_p)`` weight each
  component's spatial variance. Differentiable in the field; works on any ``(B, C, H, W)`` field (the colour
  image, or the dense motion field ``(B, 2, H, W)``).

Coordinates are normalised to [0, 1] (``x = (j + 0.5) / W``, ``y = (i + 0.5) / H``) so that spreads and
variances do not depend on the resolution.
"""

from __future__ import annotations

from typing import NamedTuple

import torch
import torch.nn.functional as F

from saltorch.saliency.features.segmentation import _check_image, graph_segmentation, segment_mean_colors
from saltorch.saliency.features.utils import FeatureModule, check_field, min_max_normalize, shrink_to_side

__all__ = [
    "SCORE_MODES",
    "SPREAD_MODES",
    "ColorSpatialDistribution",
    "DiagonalGmm",
    "GmmSpatialDistribution",
    "IndexStatistics",
    "color_spatial_distribution",
    "fit_gmm",
    "gmm_responsibilities",
    "gmm_spatial_distribution",
    "index_statistics",
    "indexed_spatial_distribution",
    "palette_index",
]

# spread span (or variance span) over colours / components below this counts as "all the same": a zero map
_FLAT_SPAN = 1e-6
# GMM components holding less than this fraction of the pixels take no part in the [0, 1] normalisation of
# V(c) and D(c): their statistics come from almost no mass and would only set a meaningless minimum or maximum
_MIN_COMPONENT_MASS = 1e-3
# diagonal variances are floored at this, in units of the field's own overall variance (see _standardise):
# a component fitted to a single value (a flat region) would otherwise collapse to zero variance
_VARIANCE_FLOOR = 1e-3
# Lloyd (hard k-means) steps between the deterministic initialisation and the EM
_KMEANS_STEPS = 5

SPREAD_MODES = ("sum", "mean")
SCORE_MODES = ("inverse", "complement")


def _check_positive_int(value: int, name: str, minimum: int = 1) -> None:
    if isinstance(value, bool) or not isinstance(value, int) or value < minimum:
        raise ValueError(f"{name}: expected an integer >= {minimum}, got {value!r}")


def _normalized_coordinates(height: int, width: int, like: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Pixel-centre coordinates in [0, 1], each flattened to ``(H W,)`` in raster order."""
    ys = (torch.arange(height, dtype=like.dtype, device=like.device) + 0.5) / height
    xs = (torch.arange(width, dtype=like.dtype, device=like.device) + 0.5) / width
    grid_y, grid_x = torch.meshgrid(ys, xs, indexing="ij")
    return grid_x.reshape(-1), grid_y.reshape(-1)


def _masked_min_max(values: torch.Tensor, mask: torch.Tensor, outside: float) -> torch.Tensor:
    """Min-max normalise ``values`` (B, K) over the entries where ``mask`` holds, per row.

    A row whose masked span is under ``_FLAT_SPAN`` becomes zeros (nothing stands out); unmasked entries get
    ``outside``.
    """
    low = torch.where(mask, values, torch.full_like(values, float("inf"))).amin(dim=1, keepdim=True)
    high = torch.where(mask, values, torch.full_like(values, float("-inf"))).amax(dim=1, keepdim=True)
    span = high - low
    flat = ~(span > _FLAT_SPAN)  # also catches a row with no masked entry (inf - inf = nan)
    scaled = (values - torch.where(flat, torch.zeros_like(low), low)) / torch.where(flat, torch.ones_like(span), span)
    scaled = torch.where(flat, torch.zeros_like(values), scaled.clamp(0.0, 1.0))
    return torch.where(mask, scaled, torch.full_like(values, outside))


# --------------------------------------------------------------------------------------------------------------
# Segmentation-based colour spatial distribution (eq. 6)
# --------------------------------------------------------------------------------------------------------------


def palette_index(colors: torch.Tensor, levels: int = 8) -> torch.Tensor:
    """Indexed-colour image: quantise each channel to ``levels`` levels, one index per quantised colour.

    Args:
        colours: ``(B, 3, H, W)`` in [0, 1] (e.g. the segment mean colours).
        levels: levels per channel; the palette has ``levels**3`` entries.

    Returns:
        ``(B, H, W)`` int64 in ``[0, levels**3)``: ``(q_r levels + q_g) levels + q_b``, ``q = floor(levels x)``.

    Example:
        >>> palette_index(torch.tensor([0.0, 0.5, 1.0]).view(1, 3, 1, 1), levels=2)
        tensor([[[3]]])
    """
    _check_image(colors, "colors")
    _check_positive_int(levels, "levels")
    quantized = (colors.detach() * levels).floor().clamp(0, levels - 1).long()
    return (quantized[:, 0] * levels + quantized[:, 1]) * levels + quantized[:, 2]


class IndexStatistics(NamedTuple):
    """Per palette colour statistics of an indexed image, each ``(B, n_colors)``."""

    count: torch.Tensor  # pixels of the colour
    spread: torch.Tensor  # spatial spread, as chosen by ``spread``
    center_distance: torch.Tensor  # mean distance of the colour's pixels to the image centre


def index_statistics(
    index: torch.Tensor, n_colors: int, spread: str = "mean", dtype: torch.dtype = torch.float32
) -> IndexStatistics:
    """Spatial spread of every colour of an indexed image (batched scatter-adds, no loop over colours).

    ``dev(p) = |x_p - mean_x(c)| + |y_p - mean_y(c)|`` in normalised coordinates, and

    * ``spread="sum"``: ``spread(c) = sum_{p in c} dev(p) / (H W)``, the printed formula divided by the pixel
      count of the image (so that it does not grow with the resolution);
    * ``spread="mean"``: ``spread(c) = sum_{p in c} dev(p) / |c|``, the mean absolute deviation: a pure
      measure of compactness, independent of the colour's area.

    Args:
        index: ``(B, H, W)`` int64 in ``[0, n_colors)``.
        n_colors: palette size.
        spread: ``"sum"`` or ``"mean"``.
        dtype: floating dtype of the statistics.

    Returns:
        :class:`IndexStatistics`; absent colours have count 0, spread 0, distance 0.
    """
    if not isinstance(index, torch.Tensor) or index.dim() != 3 or index.dtype not in (torch.int32, torch.int64):
        raise ValueError(f"index: expected an integer tensor (B, H, W), got {getattr(index, 'shape', index)!r}")
    if spread not in SPREAD_MODES:
        raise ValueError(f"spread: expected one of {SPREAD_MODES}, got {spread!r}")
    batch, height, width = index.shape
    if index.numel() and (int(index.min()) < 0 or int(index.max()) >= n_colors):
        raise ValueError(f"index: expected values in [0, {n_colors}), got [{int(index.min())}, {int(index.max())}]")
    grid_x, grid_y = _normalized_coordinates(height, width, torch.empty(0, dtype=dtype, device=index.device))
    # one slot per (frame, colour), so frames never mix in the scatter
    keys = (index.long() + n_colors * torch.arange(batch, device=index.device).view(batch, 1, 1)).reshape(-1)
    xs, ys = grid_x.repeat(batch), grid_y.repeat(batch)
    slots = batch * n_colors

    def per_color_sum(values: torch.Tensor) -> torch.Tensor:
        return values.new_zeros(slots).index_add(0, keys, values)

    count = per_color_sum(torch.ones_like(xs))
    safe_count = count.clamp(min=1.0)
    mean_x, mean_y = per_color_sum(xs) / safe_count, per_color_sum(ys) / safe_count
    deviation = (xs - mean_x[keys]).abs() + (ys - mean_y[keys]).abs()
    total_deviation = per_color_sum(deviation)
    spread_values = total_deviation / safe_count if spread == "mean" else total_deviation / float(height * width)
    center_distance = per_color_sum(torch.sqrt((xs - 0.5) ** 2 + (ys - 0.5) ** 2)) / safe_count
    shape = (batch, n_colors)
    return IndexStatistics(count.view(shape), spread_values.view(shape), center_distance.view(shape))


def indexed_spatial_distribution(
    index: torch.Tensor,
    n_colors: int,
    spread: str = "mean",
    score: str = "complement",
    center_weighting: bool = False,
    eps: float = 1e-3,
    dtype: torch.dtype = torch.float32,
) -> torch.Tensor:
    """Colour spatial distribution map of an indexed image (the part of eq. 6 after the segmentation).

    Scores per colour ``c`` (``spread`` as in :func:`index_statistics`):

    * ``score="inverse"``: ``s(c) = 1 / (spread(c) + eps)``, the printed ``1 / spread`` (``eps``, in the
      spread's units, keeps a one-pixel colour finite and caps any score at ``1 / eps``);
    * ``score="complement"``: ``s(c) = 1 - V(c)``, with ``V`` the spread min-max normalised to [0, 1] over
      the colours present, as [Liu07] normalises its variances: bounded, so a tiny colour cannot dominate
      the map by a huge ``1 / spread``.

    ``center_weighting`` multiplies by ``1 - D(c)``, ``D`` the colour's mean distance to the image centre,
    normalised to [0, 1] over the colours present ([Liu07]). Each pixel gets its colour's score; the map is
    then min-max normalised (one colour only: all zeros).

    Args:
        index: ``(B, H, W)`` int64 palette indices in ``[0, n_colors)``.
        n_colors: palette size.
        spread: ``"sum"`` or ``"mean"``.
        score: ``"inverse"`` or ``"complement"``.
        center_weighting: also weight by ``1 - D(c)`` (off here: the plain eq. 6;
            :func:`color_spatial_distribution` turns it on by default).
        eps: added to the spread by ``score="inverse"``.
        dtype: floating dtype of the map.

    Returns:
        ``(B, 1, H, W)`` in [0, 1].

    Example:
        >>> index = torch.zeros(1, 8, 8, dtype=torch.long); index[:, 3:5, 3:5] = 1
        >>> saliency = indexed_spatial_distribution(index, n_colors=2)
        >>> float(saliency[0, 0, 3, 3]), float(saliency[0, 0, 0, 0])
        (1.0, 0.0)
    """
    if score not in SCORE_MODES:
        raise ValueError(f"score: expected one of {SCORE_MODES}, got {score!r}")
    stats = index_statistics(index, n_colors, spread, dtype)
    present = stats.count > 0
    if score == "inverse":
        color_score = 1.0 / (stats.spread + eps)
    else:
        color_score = 1.0 - _masked_min_max(stats.spread, present, outside=1.0)
    if center_weighting:
        color_score = color_score * (1.0 - _masked_min_max(stats.center_distance, present, outside=1.0))
    batch, height, width = index.shape
    per_pixel = torch.gather(color_score, 1, index.long().reshape(batch, -1)).view(batch, 1, height, width)
    return min_max_normalize(per_pixel)


def color_spatial_distribution(
    image: torch.Tensor,
    sigma: float = 0.5,
    k: float = 300.0,
    min_size: int = 100,
    per_channel: bool = True,
    palette_levels: int = 8,
    working_side: int | None = 96,
    spread: str = "mean",
    score: str = "complement",
    center_weighting: bool = True,
) -> torch.Tensor:
    """Segmentation-based colour spatial distribution, eq. (6) of PAPER.md (the paper's global feature).

    graph segmentation (:func:`~saltorch.saliency.features.segmentation.graph_segmentation`) -> each segment painted
    with its mean colour -> indexed image (:func:`palette_index`: segments of equal quantised mean colour share
    an index) -> each index colour scored by its spatial spread (:func:`indexed_spatial_distribution`).

    Our reading of the damaged formula: ``f_s(p) = 1 / spread(ind(p))`` is an inverse spatial spread. Taken
    literally (``spread="sum", score="inverse"``) the total deviation also shrinks with the colour's area, so
    a few-pixel segment of its own colour gets by far the largest score and the rest of the map is crushed
    to ~0 by the min-max (on ECSSD the literal map marks a small fraction of what the objects cover);
    ``1 / mean deviation`` is crushed the same way (a tiny segment is also compact).
    The defaults keep the idea and bound the score: the spread is the mean absolute deviation
    (compactness, independent of the area), normalised to [0, 1] over the colours and complemented, as
    [Liu07] does with its variances, so a tiny colour scores at most 1 and only paints its own pixels; each
    colour is also weighted by ``1 - D(c)``, its normalised distance to the image centre, as [Liu07] does.
    The defaults are chosen by ``benchmarks/distribution_choices.py`` on ECSSD: the mean / complement reading
    with the centre weighting scores best, and the working side of 96 costs a fraction of full resolution
    for an accuracy within the noise, leaving room in the frame budget of the three static maps (figures:
    docs/feature_choices.md).

    Not differentiable: the segmentation is discrete; the map carries no gradient.

    Args:
        image: ``(B, 3, H, W)`` RGB in [0, 1].
        sigma, k, min_size: the segmenter's smoothing, scale and smallest segment; ``k`` and ``min_size`` are
            in pixels at the resolution the segmenter sees (the working resolution when ``working_side`` is
            set).
        per_channel: segment R, G, B separately and intersect (the paper), or the colour image at once.
        palette_levels: quantisation levels per channel of the indexed image (``levels**3`` colours).
        working_side: shrink the image (area average) so its long side is this before segmenting (speed:
            the segmentation dominates the cost and shrinks with the area); the map is resized back
            (bilinear). ``None``: full resolution.
        spread: ``"mean"`` (mean absolute deviation) or ``"sum"`` (the printed total).
        score: ``"complement"`` (``1 - normalised spread``) or ``"inverse"`` (``1 / spread``).
        center_weighting: also weight each colour by ``1 - D(c)`` (distance to the centre, [Liu07]); on by
            default (it raises the ECSSD max F-measure markedly).

    Returns:
        ``(B, 1, H, W)`` in [0, 1], same dtype and device as ``image``.

    Example:
        >>> image = torch.full((1, 3, 48, 48), 0.2); image[:, 0, 18:30, 18:30] = 0.9
        >>> saliency = color_spatial_distribution(image)
        >>> float(saliency[0, 0, 24, 24]), float(saliency[0, 0, 2, 2])
        (1.0, 0.0)
    """
    _check_image(image)
    _check_positive_int(palette_levels, "palette_levels")
    if working_side is not None:
        _check_positive_int(working_side, "working_side")
    batch, _, height, width = image.shape
    if image.numel() == 0:
        return image.new_zeros(batch, 1, height, width)
    with torch.no_grad():
        working = shrink_to_side(image, working_side)
        labels = graph_segmentation(working, sigma, k, min_size, per_channel)
        mean_colors = segment_mean_colors(working, labels)
        index = palette_index(mean_colors, palette_levels)
        saliency = indexed_spatial_distribution(
            index, palette_levels**3, spread, score, center_weighting, dtype=image.dtype
        )
        if saliency.shape[-2:] != (height, width):
            saliency = F.interpolate(saliency, size=(height, width), mode="bilinear", align_corners=False)
            saliency = min_max_normalize(saliency)
    return saliency


class ColorSpatialDistribution(FeatureModule):
    """Module form of :func:`color_spatial_distribution`: ``(B, 3, H, W) -> (B, 1, H, W)`` (no gradient);
    its keyword settings and defaults are the function's."""

    function = staticmethod(color_spatial_distribution)


# --------------------------------------------------------------------------------------------------------------
# GMM spatial distribution ([Liu07]; eq. 9 on the motion field)
# --------------------------------------------------------------------------------------------------------------


class DiagonalGmm(NamedTuple):
    """A batch of diagonal-covariance Gaussian mixtures, one per frame, fitted on standardised samples.

    The samples are ``(x - offset) / scale`` (per frame; ``scale`` is one number per frame so the channels
    keep their relative magnitudes); ``means`` and ``variances`` are in those units.
    """

    means: torch.Tensor  # (B, K, C)
    variances: torch.Tensor  # (B, K, C)
    log_weights: torch.Tensor  # (B, K)
    offset: torch.Tensor  # (B, C, 1)
    scale: torch.Tensor  # (B, 1, 1)


# Layout: samples are (B, C, N) and responsibilities (B, K, N), pixels last, so every reduction over the few
# channels or components runs vectorised along the pixels (a softmax over a last dim of 5 is much slower).


def _standardise(samples: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Per-frame offset (channel means, (B, C, 1)) and one scale (RMS of the channel deviations, (B, 1, 1))."""
    offset = samples.mean(dim=2, keepdim=True)
    overall_variance = ((samples - offset) ** 2).mean(dim=(1, 2), keepdim=True)
    # + a tiny constant: a flat field gives scale ~1e-6 instead of a division by zero (and sqrt'(0) = inf)
    scale = torch.sqrt(overall_variance + 1e-12)
    return offset, scale


def _lifted(samples: torch.Tensor) -> torch.Tensor:
    """``[x^2; x]`` (B, 2C, N): with it a diagonal Gaussian's quadratic form of all pixels is one matmul."""
    return torch.cat([samples * samples, samples], dim=1)


def _log_gaussians(lifted: torch.Tensor, means: torch.Tensor, variances: torch.Tensor) -> torch.Tensor:
    """``log N(x_n | mu_k, diag(var_k))`` as ``(B, K, N)`` from ``lifted = [x^2; x]`` (B, 2C, N).

    ``sum_c (x_c - mu_c)^2 / var_c = [1/var, -2 mu/var] . [x^2; x] + sum_c mu_c^2 / var_c``: one batched
    matmul instead of a (B, K, C, N) tensor. In standardised units with the variance floor the expansion
    loses at most ~1e-4 to rounding (terms up to ~1e3 in float32): negligible against the log-likelihood
    gaps that decide the responsibilities; the clamp removes a rounding dip below 0.
    """
    inverse = 1.0 / variances  # (B, K, C)
    coefficients = torch.cat([inverse, -2.0 * means * inverse], dim=-1)  # (B, K, 2C)
    mean_term = (means * means * inverse).sum(dim=-1, keepdim=True)  # (B, K, 1)
    quadratic = (coefficients @ lifted + mean_term).clamp(min=0.0)
    log_norm = torch.log(2.0 * torch.pi * variances).sum(dim=-1, keepdim=True)
    return -0.5 * (quadratic + log_norm)


def _e_step(lifted: torch.Tensor, means, variances, log_weights) -> torch.Tensor:
    """Responsibilities ``p(c | x_n)`` (B, K, N): a softmax over components, i.e. log-sum-exp (no overflow)."""
    return torch.softmax(_log_gaussians(lifted, means, variances) + log_weights.unsqueeze(-1), dim=1)


def _m_step(lifted: torch.Tensor, resp: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Weighted means, floored diagonal variances and log mixing weights from responsibilities (B, K, N)."""
    channels = lifted.shape[1] // 2
    mass = resp.sum(dim=2)  # (B, K)
    safe_mass = mass.clamp(min=1e-10).unsqueeze(-1)  # an empty component keeps finite (unused) parameters
    moments = resp @ lifted.transpose(1, 2) / safe_mass  # (B, K, 2C): E[x^2], E[x]
    second_moments, means = moments[..., :channels], moments[..., channels:]
    # E[x^2] - mu^2 loses ~1e-7 of mu^2 (standardised units: mu^2 ~ 1) to rounding, far under the floor
    variances = (second_moments - means * means).clamp(min=0.0) + _VARIANCE_FLOOR
    log_weights = torch.log(mass.clamp(min=1e-10) / lifted.shape[2])
    return means, variances, log_weights


def _cluster_means(samples: torch.Tensor, assignment: torch.Tensor, components: int, fallback) -> torch.Tensor:
    """Mean of the samples (B, C, N) of each cluster (B, K, C); an empty cluster keeps ``fallback`` (or 0)."""
    one_hot = F.one_hot(assignment, components).to(samples.dtype)  # (B, N, K)
    counts = one_hot.sum(dim=1).unsqueeze(-1)  # (B, K, 1)
    means = one_hot.transpose(1, 2) @ samples.transpose(1, 2) / counts.clamp(min=1.0)
    if fallback is not None:
        means = torch.where(counts > 0, means, fallback)
    return means


def _nearest_center(samples: torch.Tensor, centers: torch.Tensor) -> torch.Tensor:
    """Index of the nearest centre (B, N) for samples (B, C, N) and centres (B, K, C).

    ``|x - c|^2 = |c|^2 - 2 c . x + |x|^2``; the last term is the same for every centre, so it is dropped.
    """
    distances = (centers * centers).sum(-1, keepdim=True) - 2.0 * centers @ samples  # (B, K, N)
    return distances.min(dim=1).indices  # (min's indices: faster than argmin over a middle dim on the CPU)


def _deterministic_init(samples: torch.Tensor, components: int) -> torch.Tensor:
    """Centres from equal-count slices of the samples sorted along their principal axis (B, K, C).

    Deterministic (no random draw) and robust to outliers: each centre is the mean of ``N / K`` samples.
    """
    batch, _, n = samples.shape
    covariance = samples @ samples.transpose(1, 2) / n  # samples are already centred by _standardise
    principal = torch.linalg.eigh(covariance).eigenvectors[..., -1]  # (B, C), largest eigenvalue
    order = torch.argsort((principal.unsqueeze(1) @ samples).squeeze(1), dim=1)  # (B, N)
    slice_of_rank = torch.arange(n, device=samples.device) * components // n  # (N,) in [0, K)
    slice_of_sample = torch.empty_like(order).scatter_(1, order, slice_of_rank.expand(batch, n))
    return _cluster_means(samples, slice_of_sample, components, fallback=None)


def _kmeans_plus_plus_init(samples: torch.Tensor, components: int, generator: torch.Generator) -> torch.Tensor:
    """k-means++ seeding (D^2 sampling) with the given generator (B, K, C)."""
    batch, _, n = samples.shape
    points = samples.transpose(1, 2)  # (B, N, C)
    frames = torch.arange(batch, device=samples.device)
    first = torch.randint(n, (batch,), generator=generator, device=generator.device).to(samples.device)
    centers = [points[frames, first]]
    closest = ((points - centers[0].unsqueeze(1)) ** 2).sum(-1)  # (B, N)
    for _ in range(1, components):
        weights = closest + 1e-12  # all-equal samples: a uniform draw instead of an all-zero distribution
        pick = torch.multinomial(weights.cpu(), 1, generator=generator).squeeze(1).to(samples.device)
        centers.append(points[frames, pick])
        closest = torch.minimum(closest, ((points - centers[-1].unsqueeze(1)) ** 2).sum(-1))
    return torch.stack(centers, dim=1)


def fit_gmm(
    field: torch.Tensor,
    components: int = 5,
    iterations: int = 10,
    working_side: int | None = 64,
    generator: torch.Generator | None = None,
) -> DiagonalGmm:
    """Fit one diagonal-covariance Gaussian mixture per frame to the field's values (pixels as samples).

    Batched EM in torch. The field is first shrunk to ``working_side`` (area average) and standardised per
    frame (offset = channel means, one scale = overall standard deviation, so colour images in [0, 1] and
    motion fields in pixels are treated alike and the variance floor is relative). Initialisation: hard
    k-means (5 Lloyd steps) from either equal-count slices along the principal axis (``generator=None``:
    deterministic, reproducible) or k-means++ seeding drawn with ``generator``. The k-means assignment is
    taken as the first responsibilities (no gradient through that discrete choice); then ``iterations`` times
    an M-step (means, variances floored at 1e-3 of the field's variance, weights) and an E-step (log-sum-exp
    softmax). Those steps are plain tensor ops: the parameters are differentiable in ``field``.

    Args:
        field: ``(B, C, H, W)`` float.
        components: mixture components ``K``.
        iterations: EM iterations (each an M-step then an E-step), >= 1.
        working_side: long side the field is shrunk to for the fit; ``None``: no resize.
        generator: random generator for k-means++ seeding; ``None``: the deterministic initialisation.

    Returns:
        :class:`DiagonalGmm` with ``means``, ``variances`` ``(B, K, C)``, ``log_weights`` ``(B, K)``.
    """
    check_field(field)
    _check_gmm_arguments(components, iterations, working_side)
    if field.numel() == 0:
        raise ValueError(f"field: expected at least one pixel, got {tuple(field.shape)}")
    return _fit_gmm(shrink_to_side(field, working_side), components, iterations, generator)


def _check_gmm_arguments(components: int, iterations: int, working_side: int | None) -> None:
    _check_positive_int(components, "components")
    _check_positive_int(iterations, "iterations")
    if working_side is not None:
        _check_positive_int(working_side, "working_side")


def _fit_gmm(working: torch.Tensor, components: int, iterations: int, generator) -> DiagonalGmm:
    """:func:`fit_gmm` on an already shrunk, checked field."""
    samples = working.flatten(2)  # (B, C, N)
    offset, scale = _standardise(samples)
    samples = (samples - offset) / scale
    with torch.no_grad():
        plain = samples.detach()
        if generator is None:
            centers = _deterministic_init(plain, components)
        else:
            centers = _kmeans_plus_plus_init(plain, components, generator)
        for _ in range(_KMEANS_STEPS):
            centers = _cluster_means(plain, _nearest_center(plain, centers), components, fallback=centers)
        resp = F.one_hot(_nearest_center(plain, centers), components).to(samples.dtype).transpose(1, 2)
    lifted = _lifted(samples)
    for _ in range(iterations):
        means, variances, log_weights = _m_step(lifted, resp)
        resp = _e_step(lifted, means, variances, log_weights)
    means, variances, log_weights = _m_step(lifted, resp)
    return DiagonalGmm(means, variances, log_weights, offset, scale)


def gmm_responsibilities(field: torch.Tensor, mixture: DiagonalGmm) -> torch.Tensor:
    """Soft assignments ``p(c | I_p)`` of every pixel of ``field`` to the mixture's components.

    Args:
        field: ``(B, C, H, W)``; any resolution (the mixture may have been fitted on a shrunk copy).
        mixture: from :func:`fit_gmm` on the same frames.

    Returns:
        ``(B, K, H, W)``, summing to 1 over ``K``.
    """
    check_field(field)
    return _responsibilities(field, mixture)


def _responsibilities(field: torch.Tensor, mixture: DiagonalGmm) -> torch.Tensor:
    batch, _, height, width = field.shape
    samples = (field.flatten(2) - mixture.offset) / mixture.scale
    resp = _e_step(_lifted(samples), mixture.means, mixture.variances, mixture.log_weights)
    return resp.view(batch, -1, height, width)


def gmm_spatial_distribution(
    field: torch.Tensor,
    components: int = 5,
    iterations: int = 10,
    center_weighting: bool = False,
    working_side: int | None = 64,
    generator: torch.Generator | None = None,
    full_resolution: bool = False,
) -> torch.Tensor:
    """GMM spatial distribution: [Liu07]'s colour spatial distribution, and eq. (9) on a motion field.

    ``f_s(p) = sum_c p(c | I_p) (1 - V(c))`` [``x (1 - D(c))`` with ``center_weighting``], with
    ``V(c) = var_x(c) + var_y(c)`` the spatial variance of component ``c`` (normalised coordinates, pixels
    weighted by ``p(c | I_p)``) and ``D(c)`` the ``p(c | I_p)``-weighted mean distance to the image centre,
    each min-max normalised to [0, 1] over the components of the frame (components holding under 0.1 % of
    the pixels are left out of that normalisation and get ``V = D = 1``); the map is then min-max normalised.

    The mixture (diagonal covariances, :func:`fit_gmm`) is fitted on the field shrunk to ``working_side``.
    By default the responsibilities, ``V``, ``D`` and the map are computed at that working resolution and the
    map is resized back (bilinear); ``full_resolution=True`` does one more E-step on every pixel instead
    (sharper edges, slower, and on ECSSD no better). Differentiable in ``field`` (except through the discrete
    k-means initialisation, which only picks the starting point).

    On ECSSD (``benchmarks/distribution_choices.py``) the centre weighting and Lab input both help on colour
    images; the default stays the formula of eq. (9) (no centre weighting, 5 components), which also serves
    the motion field. The segmentation-based :func:`color_spatial_distribution` scores higher (figures:
    docs/feature_choices.md).

    Args:
        field: ``(B, C, H, W)`` float: a colour image or a motion field ``(B, 2, H, W)``.
        components: mixture components ([Liu07]: 5 or 6).
        iterations: EM iterations.
        center_weighting: also weight by ``1 - D(c)``.
        working_side: long side for the fit; ``None``: fit at full resolution.
        generator: k-means++ seeding with this generator; ``None``: deterministic initialisation.
        full_resolution: compute the responsibilities and the map at the field's own resolution.

    Returns:
        ``(B, 1, H, W)`` in [0, 1], same dtype and device as ``field``; a flat field gives zeros.

    Example:
        >>> image = torch.full((1, 3, 40, 40), 0.2); image[:, 1, 15:25, 15:25] = 0.8
        >>> saliency = gmm_spatial_distribution(image, components=3)
        >>> float(saliency[0, 0, 20, 20]) > 0.99, float(saliency[0, 0, 0, 0]) < 0.01
        (True, True)
    """
    check_field(field)
    _check_gmm_arguments(components, iterations, working_side)
    batch, _, height, width = field.shape
    if field.numel() == 0:
        return field.new_zeros(batch, 1, height, width)
    # one memory layout: reductions over another (a channels-last field) round differently, and the
    # k-means start, a discrete choice, can then differ
    field = field.contiguous()
    working = shrink_to_side(field, working_side)
    mixture = _fit_gmm(working, components, iterations, generator)
    resp = _responsibilities(field if full_resolution else working, mixture)
    component_score = _component_scores(resp, center_weighting)  # (B, K)
    saliency = (component_score.unsqueeze(1) @ resp.flatten(2)).view(batch, 1, *resp.shape[-2:])
    if saliency.shape[-2:] != (height, width):
        saliency = F.interpolate(saliency, size=(height, width), mode="bilinear", align_corners=False)
    return min_max_normalize(saliency)


def _component_scores(resp: torch.Tensor, center_weighting: bool) -> torch.Tensor:
    """``1 - V(c)`` [``x (1 - D(c))``] per component (B, K) from responsibilities ``(B, K, H, W)``."""
    height, width = resp.shape[-2:]
    grid_x, grid_y = _normalized_coordinates(height, width, resp)
    center_distance = torch.sqrt((grid_x - 0.5) ** 2 + (grid_y - 0.5) ** 2)
    # every weighted moment in one matmul; var = E[x^2] - E[x]^2 is safe here: coordinates are in [0, 1]
    moments = torch.stack([torch.ones_like(grid_x), grid_x, grid_y, grid_x**2 + grid_y**2, center_distance], 1)
    sums = resp.flatten(2) @ moments  # (B, K, 5)
    mass = sums[..., 0]
    safe_mass = mass.clamp(min=1e-10)
    mean_x, mean_y = sums[..., 1] / safe_mass, sums[..., 2] / safe_mass
    variance = (sums[..., 3] / safe_mass - mean_x**2 - mean_y**2).clamp(min=0.0)
    significant = mass >= _MIN_COMPONENT_MASS * height * width
    score = 1.0 - _masked_min_max(variance, significant, outside=1.0)
    if center_weighting:
        score = score * (1.0 - _masked_min_max(sums[..., 4] / safe_mass, significant, outside=1.0))
    return score


class GmmSpatialDistribution(FeatureModule):
    """Module form of :func:`gmm_spatial_distribution`: ``(B, C, H, W) -> (B, 1, H, W)`` (differentiable);
    its keyword settings and defaults are the function's. The k-means++ ``generator`` is a setting too."""

    function = staticmethod(gmm_spatial_distribution)
