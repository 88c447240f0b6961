"""Fusing feature maps into the saliency map F (PAPER.md section 3, eq. 10 with fixed weights)."""

from __future__ import annotations

from functools import partial

import torch

from saltorch.features.color import to_color_space
from saltorch.features.contrast import multi_scale_contrast
from saltorch.features.utils import check_field, min_max_normalize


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


class StaticSaliency(torch.nn.Module):
    """The static feature maps of a frame batch and their fusion: ``(B, 3, H, W) -> (B, K, H, W), (B, 1, H, W)``.

    Args:
        features: feature names, in order (so far ``"contrast"``, eq. 4).
        weights: one fixed fusion weight per feature.
        contrast: keyword arguments of :func:`~saltorch.features.contrast.multi_scale_contrast` plus
            ``color_space``.
    """

    def __init__(self, features: list[str], weights: list[float], contrast: dict | None = None) -> None:
        super().__init__()
        contrast = dict(contrast or {})
        self.color_space = contrast.pop("color_space", "rgb")
        operators = {"contrast": partial(multi_scale_contrast, **contrast)}
        unknown = [name for name in features if name not in operators]
        if unknown:
            raise ValueError(f"features: unknown {unknown}, known: {sorted(operators)}")
        if len(weights) != len(features):
            raise ValueError(f"weights: expected {len(features)}, got {len(weights)}")
        self.names = list(features)
        self._operators = [operators[name] for name in features]
        self.register_buffer("weights", torch.tensor(weights, dtype=torch.float32))

    def forward(self, frames: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        check_field(frames, "frames")
        if frames.shape[1] != 3:
            raise ValueError(f"frames: expected RGB (B, 3, H, W), got {tuple(frames.shape)}")
        colour = to_color_space(frames, self.color_space)
        maps = torch.cat([operator(colour) for operator in self._operators], dim=1)
        return maps, fuse_maps(maps, self.weights.to(maps))
