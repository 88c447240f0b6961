"""Learned saliency maps: small networks that join the fusion as one more feature (``fusion.learned``).

A model here maps frames ``(B, 3, H, W)`` RGB in [0, 1] to a map ``(B, 1, H, W)`` in [0, 1] at the frames'
size, is built with no arguments (so a config can name it, ``"saltorch.saliency.models:TinySaliencyNet"``) and loads
its weights from a ``state_dict`` checkpoint (:func:`saltorch.saliency.fusion.load_learned_map`).
``experiments/train_saliency_cnn.py`` trains them on salient-object masks: :class:`SaliencyUNet` (an encoder-decoder
with deep supervision, trained with BASNet's hybrid loss, :func:`hybrid_saliency_loss`) on DUTS-TR, and the small
:class:`TinySaliencyNet`.
"""

from __future__ import annotations

import torch
import torch.nn as nn
import torch.nn.functional as F
from kornia.losses import ssim_loss

from saltorch.saliency.features.utils import check_field

__all__ = ["DUTSSaliencyUNet", "SaliencyUNet", "TinySaliencyNet", "hybrid_saliency_loss", "saliency_loss"]


def _check_frames(frames: torch.Tensor) -> None:
    check_field(frames, "frames")
    if frames.shape[1] != 3:
        raise ValueError(f"frames: expected RGB (B, 3, H, W), got {tuple(frames.shape)}")


def _conv_block(channels_in: int, channels_out: int) -> nn.Sequential:
    """Two 3 x 3 convolutions, each with batch norm and ReLU (a U-Net stage)."""
    return nn.Sequential(
        nn.Conv2d(channels_in, channels_out, 3, padding=1, bias=False), nn.BatchNorm2d(channels_out), nn.ReLU(inplace=True),
        nn.Conv2d(channels_out, channels_out, 3, padding=1, bias=False), nn.BatchNorm2d(channels_out), nn.ReLU(inplace=True),
    )


class SaliencyUNet(nn.Module):
    """A compact encoder-decoder for salient-object detection, trained from scratch: U-Net's shape
    (Ronneberger et al. 2015) with a stride-2 stem, and a side output at every decoder stage for deep
    supervision (as U^2-Net and BASNet train theirs).

    The frames are resized to ``working_side`` x ``working_side`` (as U^2-Net resizes its input), so the net
    sees objects at the scale it trained at whatever the frame size; the stem halves that; five encoder stages
    (``widths``) halve it again four times with max pooling; the decoder upsamples bilinearly, joins the
    encoder's features of the same size and gives a map at each stage (coarse to fine). :meth:`side_logits`
    returns them all at the frames' size (the training loss takes every one); :meth:`forward` the finest,
    squashed by a sigmoid. Any frame size works.

    Args:
        widths: channels of the encoder stages, finest first.
        working_side: the side the frames are resized to (None: their own size).

    Shapes: ``forward(frames (B, 3, H, W) in [0, 1]) -> (B, 1, H, W) in (0, 1)``.

    Example:
        >>> net = SaliencyUNet().eval()
        >>> maps = net(torch.rand(1, 3, 45, 60))
        >>> maps.shape, len(net.side_logits(torch.rand(1, 3, 45, 60))), sum(p.numel() for p in net.parameters())
        (torch.Size([1, 1, 45, 60]), 4, 926116)
    """

    def __init__(self, widths: tuple[int, ...] = (16, 32, 64, 96, 128), working_side: int | None = 160) -> None:
        super().__init__()
        widths = tuple(widths)
        if len(widths) < 2 or not all(isinstance(w, int) and not isinstance(w, bool) and w >= 1 for w in widths):
            raise ValueError(f"widths: expected two or more integers >= 1, got {widths!r}")
        if working_side is not None and (isinstance(working_side, bool) or not isinstance(working_side, int)
                                         or working_side < 2 ** len(widths)):
            raise ValueError(f"working_side: expected None or an integer >= {2 ** len(widths)}, got {working_side!r}")
        self.widths, self.working_side = widths, working_side
        self.stem = nn.Sequential(nn.Conv2d(3, widths[0], 3, stride=2, padding=1, bias=False),
                                  nn.BatchNorm2d(widths[0]), nn.ReLU(inplace=True))
        self.encoder = nn.ModuleList(_conv_block(widths[max(i - 1, 0)], w) for i, w in enumerate(widths))
        stages = list(reversed(range(len(widths) - 1)))
        self.decoder = nn.ModuleList(_conv_block(widths[i + 1] + widths[i], widths[i]) for i in stages)
        self.sides = nn.ModuleList(nn.Conv2d(widths[i], 1, 3, padding=1) for i in stages)
        # ImageNet's channel statistics would be a choice of data the net never saw: the frames are centred only
        self.register_buffer("center", torch.tensor([0.5, 0.5, 0.5]).view(1, 3, 1, 1), persistent=False)

    def side_logits(self, frames: torch.Tensor) -> list[torch.Tensor]:
        """Every decoder stage's pre-sigmoid map ``(B, 1, H, W)`` at the frames' size, coarse to fine."""
        _check_frames(frames)
        size = frames.shape[-2:]
        side = self.working_side
        if side is not None and tuple(size) != (side, side):
            frames = F.interpolate(frames, size=(side, side), mode="bilinear", align_corners=False,
                                   antialias=max(size) > side)
        x = self.stem(frames - self.center)
        skips = []
        for index, stage in enumerate(self.encoder):
            x = stage(x if index == 0 else F.max_pool2d(x, 2, ceil_mode=True))
            skips.append(x)
        x = skips.pop()
        out = []
        for stage, side in zip(self.decoder, self.sides):
            skip = skips.pop()
            x = stage(torch.cat([F.interpolate(x, size=skip.shape[-2:], mode="bilinear", align_corners=False), skip], 1))
            out.append(F.interpolate(side(x), size=size, mode="bilinear", align_corners=False))
        return out

    def logits(self, frames: torch.Tensor) -> torch.Tensor:
        """The finest pre-sigmoid map ``(B, 1, H, W)``."""
        return self.side_logits(frames)[-1]

    def forward(self, frames: torch.Tensor) -> torch.Tensor:
        return torch.sigmoid(self.logits(frames))



class DUTSSaliencyUNet(SaliencyUNet):
    """:class:`SaliencyUNet` with the weights shipped in the package (``checkpoints/saliency_unet_duts.pt``):
    trained from scratch on DUTS-TR by ``experiments/train_saliency_cnn.py``; its training record, with the
    test figures on ECSSD, is ``checkpoints/saliency_unet_duts.json`` (docs/learning.md). A config names it
    with no checkpoint: ``fusion.learned.module=saltorch.saliency.models:DUTSSaliencyUNet``.
    """

    CHECKPOINT = "checkpoints/saliency_unet_duts.pt"

    def __init__(self) -> None:
        super().__init__()
        from importlib.resources import files

        with files("saltorch").joinpath(self.CHECKPOINT).open("rb") as handle:
            self.load_state_dict(torch.load(handle, map_location="cpu", weights_only=True))
        self.eval()


def hybrid_saliency_loss(logits: torch.Tensor | list[torch.Tensor], masks: torch.Tensor) -> torch.Tensor:
    """BASNet's hybrid loss (Qin et al. 2019), summed over deep-supervision outputs: binary cross-entropy (the
    pixels), 1 - SSIM over 11 x 11 Gaussian windows (the structure near edges) and 1 - soft IoU (the whole
    map), each a mean over the batch.

    Args:
        logits: ``(B, 1, H, W)`` pre-sigmoid maps, or a list of them (every side output).
        masks: ``(B, 1, H, W)`` targets in [0, 1] (soft masks as they are).

    Returns:
        0-dim tensor.
    """
    outputs = [logits] if isinstance(logits, torch.Tensor) else list(logits)
    if not outputs:
        raise ValueError("logits: expected a map or a non-empty list of maps")
    masks = masks.to(outputs[0].dtype)
    total = outputs[0].new_zeros(())
    for output in outputs:
        if output.shape != masks.shape:
            raise ValueError(f"logits, masks: expected the same shape, got {tuple(output.shape)} and {tuple(masks.shape)}")
        maps = torch.sigmoid(output)
        bce = F.binary_cross_entropy_with_logits(output, masks)
        structure = 2 * ssim_loss(maps, masks, window_size=11)  # kornia's is (1 - SSIM) / 2
        overlap = (maps * masks).sum(dim=(1, 2, 3))
        union = (maps + masks - maps * masks).sum(dim=(1, 2, 3))
        iou = (1 - overlap / union.clamp(min=1e-6)).mean()
        total = total + bce + structure + iou
    return total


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
        _check_frames(frames)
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
