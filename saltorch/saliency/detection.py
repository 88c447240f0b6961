"""Attention establishing: from saliency maps to the box of the salient object.

Two routes to a binary salient mask, both followed by the box of [Liu07], the smallest rectangle holding
``fraction`` (95 %) of the salient pixels (:func:`salient_box`):

* thresholding (issue 2): :func:`detect_salient_box` thresholds one map (Otsu, or a fixed value);
* the CRF of PAPER.md section 6 ([Liu07]): :func:`detect_salient_object` labels each pixel (1 = salient)
  by minimising

      E(A) = sum_p sum_k lambda_k F_k(a_p) + sum_(p,p') S(a_p, a_p'),
      F_k(a_p = 1) = 1 - f_k(p),  F_k(a_p = 0) = f_k(p),
      S(a_p, a_p') = gamma * |a_p - a_p'| * exp(-beta ||I_p - I_p'||^2) / d(p, p'),
      beta = 1 / (2 <||I_p - I_p'||^2>)   (mean over all neighbour pairs of the frame),

  where (p, p') runs once over each unordered pair of 8-neighbours and ``gamma`` is ``pairwise_weight``
  (1 in the paper's formula). Conventions chosen here, as [Liu07] does not spell them out:

  - d(p, p') is the pixel distance, 1 for axial and sqrt(2) for diagonal neighbours (the customary
    correction that makes a cut's cost less dependent on the boundary's orientation);
  - beta's mean is guarded (at least ``_MIN_MEAN_SQUARED_DIFFERENCE``) so a constant image gives a
    finite beta and all contrast weights 1;
  - scale: with the lambdas summing to 1 a pixel's unary costs lie in [0, 1] and the margin
    |cost_salient - cost_background| = |1 - 2 sum_k lambda_k f_k| is at most 1, while a straight boundary
    crossing flat image costs gamma * (1 + 2 / sqrt(2)) ~ 2.4 gamma per unit length. A disc of radius r
    with margin m therefore survives the smoothing when roughly r > 2 * 2.4 gamma * w / m, w the mean
    contrast weight along its boundary (near 0 on a real image edge, about 0.6 on texture): a few
    pixels for a clear map at gamma = 1, small next to an object in a 320 x 240 frame. So the default
    gamma = 1 removes speckle without eating objects.

  Two solvers:

  - :func:`crf_min_cut`: the exact minimum by one s-t min-cut per frame (PyMaxflow, Boykov-Kolmogorov);
    the energy is submodular (S >= 0), so the cut is the global optimum. Not differentiable.
  - :func:`crf_mean_field`: parallel mean-field updates in torch, differentiable w.r.t. the maps.

Thresholding, the min-cut and box extraction are not differentiable.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import cv2
import maxflow
import numpy as np
import torch

from saltorch.config import DetectionConfig, check_section, section_arguments
from saltorch.saliency.features.utils import check_field
from saltorch.saliency.fusion import fuse_maps

# ---------------------------------------------------------------------------------------------------------
# Thresholding and the box of the salient pixels
# ---------------------------------------------------------------------------------------------------------


__all__ = [
    "DEFAULT_MAP_WEIGHTS",
    "NEIGHBOR_DISTANCE_WEIGHTS",
    "NEIGHBOR_OFFSETS",
    "SOLVERS",
    "SalientObjectDetector",
    "contrast_weights",
    "crf_energy",
    "crf_mean_field",
    "crf_min_cut",
    "crf_unary",
    "detect_salient_box",
    "detect_salient_object",
    "most_salient_component",
    "otsu_threshold",
    "salient_box",
    "scale_to_unit_peak",
]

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

    A box may leave out at most ``slack = total - need`` pixels, so its top row can only be one above which
    at most ``slack`` pixels lie, and likewise its bottom row: with ``need`` at 95 % these are a few rows at
    each end. For each such pair of rows the column prefix sums are non-decreasing, so the narrowest right
    edge for every left edge is one ``searchsorted``. Vectorised over row pairs (chunked to bound memory);
    ties go to the first found (smallest top, then bottom, then left).
    """
    height, width = mask.shape
    integral = torch.zeros(height + 1, width + 1, dtype=torch.float64)
    integral[1:, 1:] = mask.double().cumsum(0).cumsum(1)
    total = float(integral[-1, -1])
    # pixel counts are integers: "at least need" is "at least ceil(need)", searched as ceil(need) - 0.5
    need = math.ceil(need - 1e-9)
    slack = total - need
    above = integral[:, -1]  # salient pixels in the rows above each row boundary
    candidate_tops = (above[:-1] <= slack).nonzero().flatten()
    candidate_bottoms = (total - above <= slack).nonzero().flatten()
    candidate_bottoms = candidate_bottoms[candidate_bottoms > 0]
    best_area, best = float("inf"), (0, 0, width, height)
    lefts = torch.arange(width + 1)
    for first in range(0, len(candidate_tops), rows_per_chunk):
        tops = candidate_tops[first : first + rows_per_chunk]
        columns = integral[candidate_bottoms][None, :, :] - integral[tops][:, None, :]  # (T, Bo, W+1)
        rights = torch.searchsorted(columns.contiguous(), (columns + need - 0.5).contiguous())
        heights = candidate_bottoms[None, :] - tops[:, None]  # (T, Bo)
        area = heights[:, :, None] * (rights - lefts)
        valid = (rights <= width) & (heights[:, :, None] > 0)
        if not valid.any():
            continue
        area = torch.where(valid, area, torch.full_like(area, torch.iinfo(area.dtype).max))
        flat = int(area.argmin())
        value = int(area.flatten()[flat])
        if value < best_area:
            t, b, left = (int(i) for i in torch.unravel_index(torch.tensor(flat), area.shape))
            best_area = value
            top, bottom = int(tops[t]), int(candidate_bottoms[b])
            best = (left, top, int(rights[t, b, left]) - left, bottom - top)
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


def most_salient_component(mask: torch.Tensor, saliency: torch.Tensor) -> torch.Tensor:
    """Keep only the 8-connected component of ``mask`` that holds the most saliency.

    Several objects at once need one box per object, where [Liu07]'s box of all the salient pixels would span
    them all. Not differentiable (OpenCV's connected components).

    Args:
        mask: ``(B, 1, H, W)`` bool salient pixels.
        saliency: ``(B, 1, H, W)`` the map the components are weighed on (its sum over each component).

    Returns:
        ``(B, 1, H, W)`` bool, one component per frame (empty where the mask is).

    Example:
        >>> mask = torch.zeros(1, 1, 6, 8, dtype=torch.bool); mask[..., 0:2, 0:2] = True; mask[..., 3:6, 4:8] = True
        >>> saliency = torch.ones(1, 1, 6, 8)
        >>> most_salient_component(mask, saliency)[0, 0].nonzero().min(0).values.tolist()
        [3, 4]
    """
    out = torch.zeros_like(mask, dtype=torch.bool)
    for b in range(mask.shape[0]):
        frame = mask[b, 0].bool().cpu().numpy().astype(np.uint8)
        count, labels = cv2.connectedComponents(frame, connectivity=8)
        if count <= 1:
            continue
        labels = torch.from_numpy(labels.astype(np.int64)).to(saliency.device).flatten()
        weight = torch.zeros(count, dtype=torch.float64, device=saliency.device)
        weight.index_add_(0, labels, saliency[b, 0].flatten().double())
        weight[0] = -1.0  # label 0 is the background
        out[b, 0] = (labels == weight.argmax()).view(mask.shape[-2:]).to(out.device)
    return out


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


# ---------------------------------------------------------------------------------------------------------
# The CRF of section 6 ([Liu07])
# ---------------------------------------------------------------------------------------------------------

#: The 4 edge directions (dy, dx) of the 8-neighbourhood, each unordered pair counted once: the edge of
#: direction d at pixel p joins p and p + (dy, dx). Right, down, down-right, down-left.
NEIGHBOR_OFFSETS: tuple[tuple[int, int], ...] = ((0, 1), (1, 0), (1, 1), (1, -1))

#: 1 / pixel distance of each direction of :data:`NEIGHBOR_OFFSETS` (1 axial, 1 / sqrt(2) diagonal).
NEIGHBOR_DISTANCE_WEIGHTS: tuple[float, ...] = (1.0, 1.0, 1 / math.sqrt(2), 1 / math.sqrt(2))

#: The paper's manual lambda for the local / regional / global maps.
DEFAULT_MAP_WEIGHTS: tuple[float, ...] = (0.3, 0.45, 0.25)

# floor of <||I_p - I_p'||^2> in beta: a constant image (mean 0) gets a finite beta; its differences are 0
# so every contrast weight is exp(0) = 1 whatever beta is
_MIN_MEAN_SQUARED_DIFFERENCE = 1e-12

SOLVERS = ("min_cut", "mean_field")


def _check_maps(maps: torch.Tensor) -> None:
    check_field(maps, "maps")
    if maps.shape[1] < 1:
        raise ValueError(f"maps: expected at least one map (B, K, H, W) with K >= 1, got {tuple(maps.shape)}")
    if maps.numel() and (maps.min() < 0 or maps.max() > 1):
        raise ValueError(
            f"maps: expected values in [0, 1], got range [{maps.min().item():.4g}, {maps.max().item():.4g}]"
        )


def _check_image(image: torch.Tensor) -> None:
    check_field(image, "image")
    if image.shape[1] != 3:
        raise ValueError(f"image: expected (B, 3, H, W), got {tuple(image.shape)}")


def _check_image_matches(maps: torch.Tensor, image: torch.Tensor) -> None:
    _check_image(image)
    if image.shape[0] != maps.shape[0] or image.shape[2:] != maps.shape[2:]:
        raise ValueError(
            f"image: expected (B, 3, H, W) = {(maps.shape[0], 3, *maps.shape[2:])} to match maps "
            f"{tuple(maps.shape)}, got {tuple(image.shape)}"
        )


def _map_weights(weights: Sequence[float] | torch.Tensor, maps: torch.Tensor) -> torch.Tensor:
    """The lambdas as a ``(K,)`` tensor of the maps' dtype and device, checked."""
    lambdas = torch.as_tensor(weights, dtype=maps.dtype, device=maps.device).flatten()
    if lambdas.numel() != maps.shape[1]:
        raise ValueError(f"weights: expected one weight per map, K = {maps.shape[1]}, got {lambdas.numel()}")
    if not torch.isfinite(lambdas).all():
        raise ValueError("weights: contains NaN or inf")
    if (lambdas < 0).any():
        raise ValueError(f"weights: expected non-negative, got {lambdas.tolist()}")
    return lambdas


def _check_pairwise_weight(pairwise_weight: float) -> None:
    if not (math.isfinite(pairwise_weight) and pairwise_weight >= 0):
        raise ValueError(f"pairwise_weight: expected finite and >= 0, got {pairwise_weight}")


def _edge_slices(dy: int, dx: int, height: int, width: int) -> tuple[slice, slice, slice, slice]:
    """Rows and columns of the pixels p whose neighbour p + (dy, dx) is inside, and of those neighbours."""
    rows, neighbor_rows = slice(0, max(height - dy, 0)), slice(dy, height)
    if dx >= 0:
        cols, neighbor_cols = slice(0, max(width - dx, 0)), slice(dx, width)
    else:
        cols, neighbor_cols = slice(-dx, width), slice(0, max(width + dx, 0))
    return rows, cols, neighbor_rows, neighbor_cols


def crf_unary(
    maps: torch.Tensor, weights: Sequence[float] | torch.Tensor = DEFAULT_MAP_WEIGHTS
) -> tuple[torch.Tensor, torch.Tensor]:
    """Unary costs of the CRF: sum_k lambda_k F_k(a_p) for each label.

    Args:
        maps: ``(B, K, H, W)`` saliency maps f_k in [0, 1].
        weights: ``(K,)`` non-negative lambda_k (the paper: 0.3 / 0.45 / 0.25 for local / regional / global).

    Returns:
        ``(cost_salient, cost_background)``, each ``(B, 1, H, W)``: sum_k lambda_k (1 - f_k) and
        sum_k lambda_k f_k. Differentiable.

    Example:
        >>> maps = torch.tensor([1.0, 0.0, 0.5]).view(1, 3, 1, 1)
        >>> [round(cost.item(), 3) for cost in crf_unary(maps)]  # 0.3 * 0 + 0.45 * 1 + 0.25 * 0.5, ...
        [0.575, 0.425]
    """
    _check_maps(maps)
    lambdas = _map_weights(weights, maps).view(1, -1, 1, 1)
    cost_background = (lambdas * maps).sum(dim=1, keepdim=True)
    cost_salient = (lambdas * (1 - maps)).sum(dim=1, keepdim=True)
    return cost_salient, cost_background


def contrast_weights(image: torch.Tensor) -> torch.Tensor:
    """Contrast weights exp(-beta ||I_p - I_p'||^2) of the 8-neighbour edges, one channel per direction.

    beta = 1 / (2 <||I_p - I_p'||^2>), the mean taken per frame over every neighbour pair (each unordered
    pair once, axial and diagonal alike); it is guarded so a constant image gives finite beta and weights 1.
    The colour scale of ``image`` does not matter (beta normalises it). The 1 / distance factor of the
    diagonals is *not* included (see :data:`NEIGHBOR_DISTANCE_WEIGHTS`).

    Args:
        image: ``(B, 3, H, W)`` float colour frames (any range, e.g. RGB or Lab).

    Returns:
        ``(B, 4, H, W)``: channel d is the weight of the edge from p to p + ``NEIGHBOR_OFFSETS[d]``,
        0 where that neighbour is outside the frame. Same dtype and device as ``image``.

    Example:
        >>> image = torch.zeros(1, 3, 1, 2)
        >>> image[..., 1] = 1.0  # one horizontal pair, its difference is the mean: beta d^2 = 1/2
        >>> contrast_weights(image)[0, 0]
        tensor([[0.6065, 0.0000]])
    """
    _check_image(image)
    batch, _, height, width = image.shape
    squared = image.new_zeros(batch, len(NEIGHBOR_OFFSETS), height, width)
    valid = torch.zeros(1, len(NEIGHBOR_OFFSETS), height, width, dtype=torch.bool, device=image.device)
    for d, (dy, dx) in enumerate(NEIGHBOR_OFFSETS):
        rows, cols, neighbor_rows, neighbor_cols = _edge_slices(dy, dx, height, width)
        difference = image[:, :, rows, cols] - image[:, :, neighbor_rows, neighbor_cols]
        squared[:, d, rows, cols] = difference.pow(2).sum(dim=1)
        valid[:, d, rows, cols] = True
    pairs = valid.sum()
    mean = squared.flatten(1).sum(dim=1) / pairs.clamp(min=1)  # (B,); 0 when there is no pair (1 x 1)
    beta = 1 / (2 * mean.clamp(min=_MIN_MEAN_SQUARED_DIFFERENCE))
    weights = torch.exp(-beta.view(-1, 1, 1, 1) * squared)
    return torch.where(valid, weights, torch.zeros_like(weights))


def _pairwise_weights(image: torch.Tensor, pairwise_weight: float, dtype: torch.dtype) -> torch.Tensor:
    """``(B, 4, H, W)`` full edge weights gamma * exp(-beta ||dI||^2) / distance, shared by both solvers."""
    distance = torch.tensor(NEIGHBOR_DISTANCE_WEIGHTS, dtype=dtype, device=image.device).view(1, -1, 1, 1)
    return pairwise_weight * distance * contrast_weights(image).to(dtype)


def crf_energy(
    labels: torch.Tensor,
    maps: torch.Tensor,
    image: torch.Tensor,
    weights: Sequence[float] | torch.Tensor = DEFAULT_MAP_WEIGHTS,
    pairwise_weight: float = 1.0,
) -> torch.Tensor:
    """The energy E(A) of a labelling (see the module docstring), for checks and comparisons.

    Args:
        labels: ``(B, 1, H, W)`` bool (or 0/1) labelling, 1 = salient.
        maps, image, weights, pairwise_weight: as in :func:`crf_min_cut`.

    Returns:
        ``(B,)`` energies in the maps' dtype.
    """
    _check_maps(maps)
    _check_image_matches(maps, image)
    _check_pairwise_weight(pairwise_weight)
    if labels.shape != (maps.shape[0], 1, *maps.shape[2:]):
        raise ValueError(f"labels: expected {(maps.shape[0], 1, *maps.shape[2:])}, got {tuple(labels.shape)}")
    cost_salient, cost_background = crf_unary(maps, weights)
    salient = labels.to(maps.dtype)
    unary = (salient * cost_salient + (1 - salient) * cost_background).flatten(1).sum(dim=1)
    edges = _pairwise_weights(image, pairwise_weight, maps.dtype)
    _, _, height, width = maps.shape
    pairwise = torch.zeros_like(unary)
    for d, (dy, dx) in enumerate(NEIGHBOR_OFFSETS):
        rows, cols, neighbor_rows, neighbor_cols = _edge_slices(dy, dx, height, width)
        cut = (salient[:, 0, rows, cols] - salient[:, 0, neighbor_rows, neighbor_cols]).abs()
        pairwise = pairwise + (cut * edges[:, d, rows, cols]).flatten(1).sum(dim=1)
    return unary + pairwise


def crf_min_cut(
    maps: torch.Tensor,
    image: torch.Tensor,
    weights: Sequence[float] | torch.Tensor = DEFAULT_MAP_WEIGHTS,
    pairwise_weight: float = 1.0,
) -> torch.Tensor:
    """The exact minimum-energy labelling of the CRF, by one s-t min-cut per frame (Boykov-Kolmogorov).

    Graph: one node per pixel, an undirected edge per 8-neighbour pair with capacity
    gamma * exp(-beta ||I_p - I_p'||^2) / distance, and terminal edges source -> p of capacity
    cost_salient(p) and p -> sink of capacity cost_background(p). A pixel left on the sink side has its
    source edge cut, so pays cost_salient: sink side = salient. Runs on the CPU (PyMaxflow, float64);
    not differentiable.

    Args:
        maps: ``(B, K, H, W)`` saliency maps in [0, 1].
        image: ``(B, 3, H, W)`` colour frames for the contrast term.
        weights: ``(K,)`` non-negative lambda_k.
        pairwise_weight: gamma >= 0, the weight of the pairwise term (0: thresholding the unaries).

    Returns:
        ``(B, 1, H, W)`` bool, True = salient, on the maps' device. Ties (equal cost) are resolved by the
        solver.

    Example:
        >>> maps = torch.zeros(1, 3, 20, 20)
        >>> maps[..., 5:15, 5:15] = 0.9
        >>> crf_min_cut(maps, maps.clone()).sum().item()
        100
    """
    _check_maps(maps)
    _check_image_matches(maps, image)
    _check_pairwise_weight(pairwise_weight)
    cost_salient, cost_background = crf_unary(maps, weights)
    edges = _pairwise_weights(image, pairwise_weight, torch.float64).cpu().numpy()
    cost_salient = cost_salient.detach().double().cpu().numpy()
    cost_background = cost_background.detach().double().cpu().numpy()
    batch, _, height, width = maps.shape
    masks = np.zeros((batch, 1, height, width), dtype=bool)
    structures = []
    for dy, dx in NEIGHBOR_OFFSETS:
        structure = np.zeros((3, 3))
        structure[1 + dy, 1 + dx] = 1  # one edge p -> p + (dy, dx); symmetric=True adds the way back
        structures.append(structure)
    for b in range(batch):
        graph = maxflow.Graph[float]()
        nodes = graph.add_grid_nodes((height, width))
        for d, structure in enumerate(structures):
            graph.add_grid_edges(nodes, weights=edges[b, d], structure=structure, symmetric=True)
        graph.add_grid_tedges(nodes, cost_salient[b, 0], cost_background[b, 0])
        graph.maxflow()
        masks[b, 0] = graph.get_grid_segments(nodes)  # True = sink side = salient (see above)
    return torch.from_numpy(masks).to(maps.device)


def crf_mean_field(
    maps: torch.Tensor,
    image: torch.Tensor,
    weights: Sequence[float] | torch.Tensor = DEFAULT_MAP_WEIGHTS,
    pairwise_weight: float = 1.0,
    iterations: int = 10,
    temperature: float = 0.5,
) -> torch.Tensor:
    """Mean-field marginals q(a_p = 1) of the CRF's Gibbs distribution exp(-E(A) / T): differentiable.

    With |a_p - a_p'| = a_p (1 - a_p') + (1 - a_p) a_p', the expected energy of each label of p under the
    neighbours' marginals is

        E_p(1) = cost_salient(p) + sum_p' w_pp' (1 - q_p'),    E_p(0) = cost_background(p) + sum_p' w_pp' q_p',

    w_pp' the full edge weights of :func:`crf_min_cut`, so the update q_p = softmax(-E_p / T)(1) is

        q_p = sigmoid((cost_background(p) - cost_salient(p) + m_p) / T),   m_p = sum_p' w_pp' (2 q_p' - 1),

    started from the unaries alone (m = 0) and applied to all pixels at once (parallel, batched; neighbour
    sums by shifted tensors). The temperature T sets the softness: T = 1 is the energy's own Gibbs
    distribution, but its unary margins are at most 1, so q would stay within [0.27, 0.73] on
    the clearest map; T = 0.5 (the default) makes clear pixels confident (q up to 0.88 from the unary, more
    with agreeing neighbours) while keeping gradients alive. Smaller T tends to the iterated conditional
    modes of the energy (mask closer to the min-cut, gradients sharper and vanishing).

    Args:
        maps: ``(B, K, H, W)`` saliency maps in [0, 1]; gradients flow to them.
        image: ``(B, 3, H, W)`` colour frames for the contrast term (treated as constant).
        weights: ``(K,)`` non-negative lambda_k.
        pairwise_weight: gamma >= 0.
        iterations: number of mean-field updates >= 0 (0: the unary softmax only).
        temperature: T > 0.

    Returns:
        ``(B, 1, H, W)`` q(a_p = 1) in [0, 1], the maps' dtype.

    Example:
        >>> maps = torch.zeros(1, 3, 20, 20)
        >>> maps[..., 5:15, 5:15] = 0.9
        >>> (crf_mean_field(maps, maps.clone()) > 0.5).sum().item()
        100
    """
    _check_maps(maps)
    _check_image_matches(maps, image)
    _check_pairwise_weight(pairwise_weight)
    if not (isinstance(iterations, int) and iterations >= 0):
        raise ValueError(f"iterations: expected an int >= 0, got {iterations!r}")
    if not (math.isfinite(temperature) and temperature > 0):
        raise ValueError(f"temperature: expected finite and > 0, got {temperature}")
    cost_salient, cost_background = crf_unary(maps, weights)
    unary_margin = cost_background - cost_salient  # > 0 where the unaries prefer salient
    edges = _pairwise_weights(image.detach(), pairwise_weight, maps.dtype)  # (B, 4, H, W)
    q = torch.sigmoid(unary_margin / temperature)
    for _ in range(iterations):
        spin = 2 * q - 1  # E[2 a - 1]: +1 salient, -1 background
        message = torch.zeros_like(q)
        for d, (dy, dx) in enumerate(NEIGHBOR_OFFSETS):
            edge = edges[:, d : d + 1]
            # edge d at p joins p and p + (dy, dx); it is 0 where the neighbour is outside, so the values
            # torch.roll wraps around always meet a zero weight
            message = message + edge * torch.roll(spin, shifts=(-dy, -dx), dims=(2, 3))  # from p + offset
            message = message + torch.roll(edge * spin, shifts=(dy, dx), dims=(2, 3))  # from p - offset
        q = torch.sigmoid((unary_margin + message) / temperature)
    return q


def scale_to_unit_peak(maps: torch.Tensor, weights: Sequence[float] | torch.Tensor) -> torch.Tensor:
    """Divide each frame's maps by the peak of their weighted sum ``max_p sum_k lambda_k f_k(p)`` (clamped to 1).

    The unaries label a pixel salient where ``sum_k lambda_k f_k > 1/2``. [Liu07] learned lambda, which sets
    that scale; with the paper's hand-set 0.3 / 0.45 / 0.25 and min-max normalised maps, the weighted sum
    rarely reaches 1/2 (the local contrast is sparse, so its 0.3 mostly adds nothing) and the mask shrinks to
    the peak. Scaling the peak to 1 puts the decision at half the frame's strongest saliency. Measured on the
    first 40 ECSSD images at 320 px: mask F-measure 0.47 -> 0.71, box F 0.47 -> 0.72.

    Args:
        maps: ``(B, K, H, W)`` in [0, 1].
        weights: ``(K,)`` lambda_k.

    Saliency maps are relative to their frame (min-max normalised), and so is this: the most salient pixel of
    any frame with some saliency is labelled salient by the unaries.

    Returns:
        ``(B, K, H, W)`` in [0, 1]; a frame whose weighted sum is 0 everywhere is returned unchanged.
    """
    weights = torch.as_tensor(weights, dtype=maps.dtype, device=maps.device)
    if weights.shape != (maps.shape[1],):
        raise ValueError(f"weights: expected ({maps.shape[1]},), one per map, got {tuple(weights.shape)}")
    peak = (maps * weights[None, :, None, None] / weights.sum().clamp(min=1e-12)).sum(1, keepdim=True).amax((2, 3), keepdim=True)
    return torch.where(peak > 0, (maps / peak.clamp(min=1e-12)).clamp(0, 1), maps)


def detect_salient_object(
    maps: torch.Tensor,
    image: torch.Tensor,
    weights: Sequence[float] | torch.Tensor = DEFAULT_MAP_WEIGHTS,
    solver: str = "min_cut",
    pairwise_weight: float = 1.0,
    box_fraction: float = 0.95,
    iterations: int = 10,
    temperature: float = 0.5,
    unit_peak: bool = True,
    single_component: bool = False,
) -> tuple[torch.Tensor, torch.Tensor]:
    """Detection (attention establishing) by the CRF of [Liu07]: the salient mask, then its box.

    Args:
        maps: ``(B, K, H, W)`` saliency maps in [0, 1] (the paper: local, regional, global).
        image: ``(B, 3, H, W)`` colour frames for the contrast term.
        weights: ``(K,)`` non-negative lambda_k.
        solver: ``"min_cut"`` (exact, :func:`crf_min_cut`) or ``"mean_field"`` (:func:`crf_mean_field`,
            mask q > 0.5).
        pairwise_weight: gamma >= 0.
        box_fraction: in (0, 1], the fraction of the salient pixels the box must hold.
        iterations, temperature: of the mean field (ignored by the min-cut).
        unit_peak: first scale the maps with :func:`scale_to_unit_peak`, so the most salient pixel gets the
            full unary margin (see there why).
        single_component: keep only the mask's most salient connected component
            (:func:`most_salient_component`): one object's box when several are salient.

    Returns:
        ``(mask, boxes)``: ``(B, 1, H, W)`` bool, and ``(B, 4)`` float ``(x, y, w, h)`` from
        :func:`salient_box`, a NaN row where nothing is salient. Not differentiable.

    Example:
        >>> maps = torch.zeros(1, 3, 20, 20)
        >>> maps[..., 5:15, 2:12] = 0.9
        >>> detect_salient_object(maps, maps.clone())[1]
        tensor([[ 2.,  5., 10., 10.]])
    """
    if solver not in SOLVERS:
        raise ValueError(f"solver: expected one of {SOLVERS}, got {solver!r}")
    if not 0 < box_fraction <= 1:
        raise ValueError(f"box_fraction: expected in (0, 1], got {box_fraction}")
    if unit_peak:
        maps = scale_to_unit_peak(maps, weights)
    if solver == "min_cut":
        mask = crf_min_cut(maps, image, weights, pairwise_weight)
    else:
        with torch.no_grad():
            q = crf_mean_field(maps, image, weights, pairwise_weight, iterations, temperature)
        mask = q > 0.5
    if single_component:
        weighted = (maps * torch.as_tensor(weights, dtype=maps.dtype, device=maps.device).view(1, -1, 1, 1)).sum(1, keepdim=True)
        mask = most_salient_component(mask, weighted)
    return mask, salient_box(mask, box_fraction)


class SalientObjectDetector:
    """Attention establishing as the ``detection`` config section says: the box of the salient object.

    ``method: crf``: :func:`detect_salient_object` (the CRF over the feature maps with the fixed weights as its
    lambda_k, solved by ``solver``); ``threshold``: the fused map thresholded (:func:`detect_salient_box`).

    Args:
        config: the ``detection`` section (:class:`~saltorch.config.DetectionConfig`); ``None``: the
            config's defaults.
        single_component: keep the mask's most salient connected component only (several objects tracked:
            one object's box per detection).

    Shapes: ``detector(maps (B, K, H, W), frames (B, 3, H, W), weights (K,)) -> (mask (B, 1, H, W) bool,
    boxes (B, 4))``, a NaN box where nothing is salient.

    Example:
        >>> maps = torch.zeros(1, 3, 20, 20); maps[..., 5:15, 2:12] = 0.9
        >>> SalientObjectDetector()(maps, maps.clone(), [0.3, 0.45, 0.25])[1]
        tensor([[ 2.,  5., 10., 10.]])
    """

    def __init__(self, config=None, single_component: bool = False) -> None:
        self.config = check_section(DetectionConfig() if config is None else config, "detection")
        self.single_component = bool(single_component)

    @classmethod
    def from_config(cls, config) -> SalientObjectDetector:
        """The detection of a whole :class:`~saltorch.config.Config`: ``detection``, one component per box
        when ``tracker.objects`` > 1."""
        return cls(config.detection, single_component=config.tracker.objects > 1)

    def __call__(
        self, maps: torch.Tensor, frames: torch.Tensor, weights: Sequence[float] | torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor]:
        settings = self.config
        if settings.method == "threshold":
            fused = fuse_maps(maps, weights)
            level = otsu_threshold(fused) if settings.threshold is None else torch.full((len(fused),), settings.threshold)
            mask = fused > level.to(fused)[:, None, None, None]  # as detect_salient_box
            return mask, salient_box(mask, settings.box_fraction)
        return detect_salient_object(maps, frames, weights, single_component=self.single_component,
                                     **section_arguments(detect_salient_object, settings))
