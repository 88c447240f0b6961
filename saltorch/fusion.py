"""From frames to the saliency map F: the feature maps (PAPER.md section 1) and their fusion (eq. 10).

:data:`STATIC_FEATURES` names every static feature the config can ask for and builds its operator from the
features config; :class:`StaticSaliency` computes the chosen maps for a batch of frames and fuses them with
fixed weights (the paper's 0.3 / 0.45 / 0.25 for local / regional / global).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from functools import partial

import torch

from saltorch.features.color import to_color_space
from saltorch.features.contrast import multi_scale_contrast
from saltorch.features.distribution import color_spatial_distribution, gmm_spatial_distribution
from saltorch.features.histogram import center_surround_histogram
from saltorch.features.utils import check_field, min_max_normalize

FeatureOperator = Callable[[torch.Tensor], torch.Tensor]

# value ranges of the colour spaces of saltorch.features.color, for the histogram bins
_COLOR_RANGES = {"rgb": (0.0, 1.0), "lab": ((0.0, 1.0), (-1.0, 1.0), (-1.0, 1.0))}


def fuse_maps(maps: torch.Tensor, weights: torch.Tensor) -> torch.Tensor:
    """``F = sum_k w_k f_k``, normalised to [0, 1] per frame.

    Args:
        maps: ``(B, K, H, W)`` feature maps, one channel per feature, each in [0, 1].
        weights: ``(K,)`` or ``(B, K)`` non-negative weights (normalised here to sum 1).

    Returns:
        ``(B, 1, H, W)`` fused map in [0, 1]; differentiable in maps and weights.
    """
    check_field(maps, "maps")
    weights = torch.as_tensor(weights, dtype=maps.dtype, device=maps.device)
    if weights.dim() == 1:
        weights = weights.expand(maps.shape[0], -1)
    if weights.shape != maps.shape[:2]:
        raise ValueError(f"weights: expected (K={maps.shape[1]},) or (B, K), got {tuple(weights.shape)}")
    if (weights < 0).any() or (weights.sum(-1) <= 0).any():
        raise ValueError(f"weights: expected non-negative weights with a positive sum, got {weights.tolist()}")
    weights = weights / weights.sum(dim=-1, keepdim=True)
    fused = (maps * weights[:, :, None, None]).sum(dim=1, keepdim=True)
    return min_max_normalize(fused)


def _in_color_space(operator: FeatureOperator, space: str) -> FeatureOperator:
    return lambda frames: operator(to_color_space(frames, space))


def _contrast(features) -> FeatureOperator:
    settings = features.contrast
    operator = partial(multi_scale_contrast, levels=settings.levels, window=settings.window)
    return _in_color_space(operator, settings.color_space)


def _center_surround(features) -> FeatureOperator:
    settings = features.center_surround
    operator = partial(
        center_surround_histogram,
        value_range=_COLOR_RANGES[settings.color_space],
        bins=settings.bins,
        mode=settings.mode,
        sizes=tuple(settings.sizes),
        aspect_ratios=tuple(settings.aspect_ratios),
        stride=settings.stride,
        working_side=settings.working_side,
    )
    return _in_color_space(operator, settings.color_space)


def _distribution_segmentation(features) -> FeatureOperator:
    settings = features.distribution.segmentation
    return partial(
        color_spatial_distribution,
        sigma=settings.sigma,
        k=settings.k,
        min_size=settings.min_size,
        per_channel=settings.per_channel,
        palette_levels=settings.palette_levels,
        working_side=settings.working_side,
        spread=settings.spread,
        score=settings.score,
        center_weighting=settings.center_weighting,
    )


def _distribution_gmm(features) -> FeatureOperator:
    settings = features.distribution.gmm
    operator = partial(
        gmm_spatial_distribution,
        components=settings.components,
        iterations=settings.iterations,
        center_weighting=settings.center_weighting,
        working_side=settings.working_side,
    )
    return _in_color_space(operator, settings.color_space)


def _distribution(features) -> FeatureOperator:
    method = features.distribution.method
    return _distribution_segmentation(features) if method == "segmentation" else _distribution_gmm(features)


STATIC_FEATURES: dict[str, Callable[..., FeatureOperator]] = {
    "contrast": _contrast,  # eq. 4, local
    "center_surround": _center_surround,  # eq. 5, regional
    "distribution": _distribution,  # eq. 6 or [Liu07]'s GMM, global: features.distribution.method
    "distribution_segmentation": _distribution_segmentation,
    "distribution_gmm": _distribution_gmm,
}


class StaticSaliency(torch.nn.Module):
    """The static feature maps of frames and their fixed-weight fusion.

    Args:
        features: a :class:`~saltorch.config.FeaturesConfig` (settings of every operator).
        names: the features to compute, keys of :data:`STATIC_FEATURES`, in order.
        weights: one non-negative fusion weight per name.

    Shapes: ``forward(frames (B, 3, H, W) RGB in [0, 1]) -> (maps (B, K, H, W), fused (B, 1, H, W))``.
    """

    def __init__(self, features, names: Sequence[str], weights: Sequence[float]) -> None:
        super().__init__()
        unknown = [name for name in names if name not in STATIC_FEATURES]
        if unknown:
            raise ValueError(f"names: unknown features {unknown}, known: {sorted(STATIC_FEATURES)}")
        if len(weights) != len(names):
            raise ValueError(f"weights: expected {len(names)}, one per feature, got {len(weights)}")
        self.names = list(names)
        self.operators = {name: STATIC_FEATURES[name](features) for name in self.names}
        self.register_buffer("weights", torch.tensor(list(weights), dtype=torch.float32))

    def feature_maps(self, frames: torch.Tensor) -> torch.Tensor:
        """``(B, K, H, W)``: the maps of :attr:`names`, each in [0, 1]."""
        check_field(frames, "frames")
        if frames.shape[1] != 3:
            raise ValueError(f"frames: expected RGB (B, 3, H, W), got {tuple(frames.shape)}")
        return torch.cat([self.operators[name](frames) for name in self.names], dim=1)

    def forward(self, frames: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        maps = self.feature_maps(frames)
        return maps, fuse_maps(maps, self.weights.to(maps))
