"""Learned saliency maps: small networks that join the fusion as one more feature (``fusion.learned``).

A model here maps frames ``(B, 3, H, W)`` RGB in [0, 1] to a map ``(B, 1, H, W)`` in [0, 1] at the frames'
size, is built with no arguments (so a config can name it, ``"saltorch.saliency.models:TinySaliencyNet"``) and loads
its weights from a ``state_dict`` checkpoint (:func:`saltorch.saliency.fusion.load_learned_map`).
``experiments/train_saliency_cnn.py`` trains :class:`TinySaliencyNet` on salient-object masks.
"""

from __future__ import annotations

import torch
import torch.nn as nn
import torch.nn.functional as F

from saltorch.saliency.features.utils import check_field

__all__ = ["TinySaliencyNet", "saliency_loss"]


class TinySaliencyNet(nn.Module):
    """A small fully convolutional saliency network (about 25k parameters with the default width).

    Design, after the hand-made features it joins: the input is the centred colour plus two coordinate
    channels (salient objects sit near the centre more often, [Liu07]'s centre weighting); two stride-2 and
    two dilated convolutions give a receptive field of 55 input pixels at a quarter of the resolution;
    the head sees each position's features and their difference from the image's mean features (a learned
    global contrast, the idea of the colour spatial distribution). The logits are upsampled bilinearly to the
    frames' size and squashed by a sigmoid. Any frame size works (the coordinates are in [-1, 1]).

    Args:
        width: channels of the first layer (the others use twice as many).

    Shapes: ``forward(frames (B, 3, H, W) in [0, 1]) -> (B, 1, H, W) in (0, 1)``.

    Example:
        >>> net = TinySaliencyNet()
        >>> maps = net(torch.rand(2, 3, 37, 50))
        >>> maps.shape, bool(((maps > 0) & (maps < 1)).all()), sum(p.numel() for p in net.parameters())
        (torch.Size([2, 1, 37, 50]), True, 24929)
    """

    def __init__(self, width: int = 16) -> None:
        super().__init__()
        if isinstance(width, bool) or not isinstance(width, int) or width < 1:
            raise ValueError(f"width: expected an integer >= 1, got {width!r}")
        wide = 2 * width
        self.encoder = nn.Sequential(
            nn.Conv2d(5, width, 3, stride=2, padding=1),
            nn.ReLU(inplace=True),
            nn.Conv2d(width, wide, 3, stride=2, padding=1),
            nn.ReLU(inplace=True),
            nn.Conv2d(wide, wide, 3, padding=2, dilation=2),
            nn.ReLU(inplace=True),
            nn.Conv2d(wide, wide, 3, padding=4, dilation=4),
            nn.ReLU(inplace=True),
        )
        self.head = nn.Sequential(nn.Conv2d(2 * wide, width, 1), nn.ReLU(inplace=True), nn.Conv2d(width, 1, 1))

    def logits(self, frames: torch.Tensor) -> torch.Tensor:
        """The pre-sigmoid map ``(B, 1, H, W)`` (what :func:`saliency_loss` takes)."""
        check_field(frames, "frames")
        if frames.shape[1] != 3:
            raise ValueError(f"frames: expected RGB (B, 3, H, W), got {tuple(frames.shape)}")
        batch, _, height, width = frames.shape
        ys = torch.linspace(-1.0, 1.0, height, device=frames.device, dtype=frames.dtype)
        xs = torch.linspace(-1.0, 1.0, width, device=frames.device, dtype=frames.dtype)
        grid = torch.stack(torch.meshgrid(ys, xs, indexing="ij")).expand(batch, -1, -1, -1)
        features = self.encoder(torch.cat([frames - 0.5, grid], dim=1))
        contrast = features - features.mean(dim=(-2, -1), keepdim=True)
        logits = self.head(torch.cat([features, contrast], dim=1))
        return F.interpolate(logits, size=(height, width), mode="bilinear", align_corners=False)

    def forward(self, frames: torch.Tensor) -> torch.Tensor:
        return torch.sigmoid(self.logits(frames))


def saliency_loss(logits: torch.Tensor, masks: torch.Tensor) -> torch.Tensor:
    """Binary cross-entropy of map logits ``(B, 1, H, W)`` against masks ``(B, 1, H, W)`` in {0, 1} (or soft),
    with positives weighted by the negatives-to-positives ratio of the batch so a small object is not drowned
    by its background; a 0-dim tensor."""
    if logits.shape != masks.shape:
        raise ValueError(f"logits, masks: expected the same shape, got {tuple(logits.shape)} and {tuple(masks.shape)}")
    masks = masks.to(logits.dtype)
    positives = masks.sum()
    balance = ((masks.numel() - positives) / positives.clamp(min=1.0)).clamp(max=10.0)
    return F.binary_cross_entropy_with_logits(logits, masks, pos_weight=balance.detach())
