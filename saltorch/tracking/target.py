"""Target saliency (top-down): how much each pixel's colour belongs to the tracked object rather than to what
surrounds it, beyond the paper.

The paper's F is bottom-up: it finds what stands out in the scene, which is the target only where the target
is the scene's most salient thing. A target-specific map follows the distractor-aware tracker's colour model
(DAT, Possegger et al., CVPR 2015): with ``H_O`` the joint RGB histogram of the object's box and ``H_S`` that
of its surround (the box enlarged by ``surround``, the box itself left out),
``P(object | colour) = H_O(colour) / (H_O(colour) + H_S(colour))``, 0.5 for a colour seen in neither; the
model is learnt on the first box and blended with each confident estimate's at ``update``
(``P_t = (1 - update) P_{t-1} + update P``).

DAT's distractor-aware part (``distractors: true``): a second table, the object against the look-alikes the
tracker found near it (regions ``D``, :func:`saltorch.tracking.attention.look_alikes`),
``P(object | colour) = H_O / (H_O + H_D)`` (DAT's eq. 5), blended in the same way (with the surround's table on
frames without look-alikes, as DAT does); the map is the mean of the two tables' (DAT's 0.5 / 0.5), so a
colour the object shares with a nearby look-alike counts for less.

Shapes: frames ``(B, 3, H, W)`` RGB in [0, 1]; boxes ``(B, 4)`` ``(x, y, w, h)`` pixels; a model is a table
``(B, bins ** 3)`` of probabilities; maps ``(B, 1, H, W)`` in [0, 1]. The counts and the look-up are batched
over frames; the quantisation is not differentiable (the map is, in the table).
"""

from __future__ import annotations

import logging
import math

import torch

from saltorch.config import TargetConfig, check_section
from saltorch.saliency.features.histogram import quantize_field
from saltorch.saliency.features.utils import check_field

__all__ = ["TargetColorModel", "object_distractor_likelihood", "object_surround_likelihood", "region_masks",
           "target_probability_map"]

log = logging.getLogger(__name__)


def region_masks(size: tuple[int, int], boxes: torch.Tensor, surround: float,
                 origin: tuple[int, int] = (0, 0)) -> tuple[torch.Tensor, torch.Tensor]:
    """The pixels whose centre lies in each box, and in its surround (the box grown ``surround`` times about its
    centre, clipped to the frame, the box left out): two ``(B, H, W)`` bool masks of the ``size`` ``(H, W)``
    pixels from ``origin`` ``(x, y)`` (a part of the frame: the frame from ``(0, 0)``)."""
    height, width = size
    boxes = boxes.to(torch.float64)
    x0, y0, w, h = boxes.unbind(-1)
    cx, cy = x0 + w / 2, y0 + h / 2
    xs = torch.arange(width, dtype=torch.float64, device=boxes.device) + (origin[0] + 0.5)
    ys = torch.arange(height, dtype=torch.float64, device=boxes.device) + (origin[1] + 0.5)

    def inside(half_w: torch.Tensor, half_h: torch.Tensor) -> torch.Tensor:
        in_x = (xs[None] - cx[:, None]).abs() < half_w[:, None]
        in_y = (ys[None] - cy[:, None]).abs() < half_h[:, None]
        return in_y[:, :, None] & in_x[:, None, :]

    box = inside(w / 2, h / 2)
    return box, inside(w * surround / 2, h * surround / 2) & ~box


def object_surround_likelihood(frames: torch.Tensor, boxes: torch.Tensor, bins: int = 16,
                               surround: float = 1.9, index: torch.Tensor | None = None) -> tuple[torch.Tensor, torch.Tensor]:
    """DAT's object-vs-surround colour likelihood of each frame's box: ``P(object | colour)`` per joint bin.

    Args:
        frames: ``(B, 3, H, W)`` RGB in [0, 1]; boxes: ``(B, 4)``.
        bins: bins per RGB channel (joint: ``bins ** 3``; DAT: 16).
        surround: the surround is the box grown this many times (DAT: 1.9 on each side's length).
        index: ``(B, H, W)`` the frames' joint bins when already quantised (:func:`quantize_field`; the
            frames' colours are then not read, nor checked).

    Returns:
        ``(table (B, bins ** 3), has_surround (B,) bool)``: ``H_O / (H_O + H_S)`` from raw pixel counts, 0.5
        where a colour is in neither region; ``has_surround`` is False where the surround holds no pixel (a box
        that fills the frame), whose table then says nothing (0.5, or 1 on the object's colours).

    Example:
        >>> frames = torch.zeros(1, 3, 20, 20); frames[:, 0, 5:15, 5:15] = 1.0  # a red square on black
        >>> table, ok = object_surround_likelihood(frames, torch.tensor([[5.0, 5.0, 10.0, 10.0]]), bins=2)
        >>> table[0, [0, 4, 7]].tolist(), ok.tolist()  # black: surround only; red: object only; white: unseen
        ([0.0, 1.0, 0.5], [True])
    """
    check_field(frames, "frames", values=index is None)  # given bins: the colours are not read
    if frames.shape[1] != 3 or boxes.shape != (frames.shape[0], 4):
        raise ValueError(f"frames, boxes: expected (B, 3, H, W) and (B, 4), got {tuple(frames.shape)}, {tuple(boxes.shape)}")
    index = quantize_field(frames, bins) if index is None else index  # (B, H, W)
    # only the pixels in a surround count: the masks are made on the part of the frame the surrounds cover
    # (3 % of it for a box a tenth of the frame's height), the counts being the same whole numbers
    left, top, right, bottom = _covering_pixels(boxes, max(surround, 1.0), tuple(frames.shape[-2:]))
    box, ring = region_masks((bottom - top, right - left), boxes, surround, (left, top))
    index = index[:, top:bottom, left:right].flatten(1)
    return _object_likelihood(index, box, ring, bins ** 3).to(frames.dtype), ring.flatten(1).any(dim=1)


def _covering_pixels(boxes: torch.Tensor, grow: float, size: tuple[int, int]) -> tuple[int, int, int, int]:
    """``(left, top, right, bottom)`` (right, bottom past the end) of the frame's pixels that hold every pixel
    whose centre is inside one of ``boxes`` ``(B, 4)`` grown ``grow`` times about its centre (with a pixel to
    spare); the whole frame when a box is not finite."""
    height, width = size
    boxes = boxes.detach().to(torch.float64)
    centers, halves = boxes[:, :2] + boxes[:, 2:] / 2, boxes[:, 2:] * grow / 2
    low, high = (centers - halves).amin(dim=0).tolist(), (centers + halves).amax(dim=0).tolist()
    if not all(math.isfinite(v) for v in (*low, *high)):
        return 0, 0, width, height
    left = min(width, max(0, math.floor(low[0] - 0.5)))
    top = min(height, max(0, math.floor(low[1] - 0.5)))
    right = max(left, min(width, math.ceil(high[0] + 0.5)))
    bottom = max(top, min(height, math.ceil(high[1] + 0.5)))
    return left, top, right, bottom


def _object_likelihood(index: torch.Tensor, on_object: torch.Tensor, on_other: torch.Tensor,
                       num_bins: int) -> torch.Tensor:
    """``H_O / (H_O + H_other)`` per joint bin ``(B, num_bins)`` float64 from the pixels' bins ``(B, H W)`` and
    the two regions' masks ``(B, H, W)``, counted exactly; 0.5 for a colour in neither."""
    counts = torch.zeros(2, index.shape[0], num_bins, dtype=torch.float64, device=index.device)
    counts[0].scatter_add_(1, index, on_object.flatten(1).to(torch.float64))
    counts[1].scatter_add_(1, index, on_other.flatten(1).to(torch.float64))
    total = counts[0] + counts[1]
    return torch.where(total > 0, counts[0] / total.clamp(min=1.0), torch.full_like(total, 0.5))


def object_distractor_likelihood(frame: torch.Tensor, box: torch.Tensor, distractors: torch.Tensor, bins: int = 16,
                                 index: torch.Tensor | None = None) -> torch.Tensor:
    """DAT's object-vs-distractor colour likelihood (its eq. 5): ``H_O / (H_O + H_D)`` per joint bin, with
    ``H_D`` the colours of the pixels in any of the ``distractors`` boxes ``(M, 4)`` (the object's box left
    out), 0.5 for a colour in neither.

    Args:
        frame: ``(1, 3, H, W)`` RGB in [0, 1]; box: ``(4,)``; index: ``(1, H, W)`` its joint bins when
            already quantised (its colours are then not read, nor checked).

    Returns:
        ``(1, bins ** 3)``.

    Example:
        >>> frame = torch.zeros(1, 3, 20, 40); frame[:, 0, 5:15, 5:15] = 1.0  # a red target ...
        >>> frame[:, 2, 5:15, 10:15] = 1.0  # ... whose right half is magenta
        >>> frame[:, 0, 5:15, 25:35] = 1.0  # and a red look-alike
        >>> table = object_distractor_likelihood(frame, torch.tensor([5.0, 5, 10, 10]), torch.tensor([[25.0, 5, 10, 10]]), bins=2)
        >>> table[0, [4, 5, 0]].tolist()  # red: 50 of its 150 pixels on the object; magenta: only there; black: neither
        [0.3333333432674408, 1.0, 0.5]
    """
    check_field(frame, "frame", values=index is None)
    index = (quantize_field(frame, bins) if index is None else index).flatten(1)
    size = tuple(frame.shape[-2:])
    on_object = region_masks(size, box.reshape(1, 4), 1.0)[0]  # (the surround of factor 1 is empty)
    on_distractors = region_masks(size, distractors.reshape(-1, 4), 1.0)[0]
    on_distractors = on_distractors.any(dim=0, keepdim=True) & ~on_object
    return _object_likelihood(index, on_object, on_distractors, bins ** 3).to(frame.dtype)


def target_probability_map(frames: torch.Tensor, table: torch.Tensor, bins: int,
                           index: torch.Tensor | None = None) -> torch.Tensor:
    """Each pixel's ``P(object | colour)``: the table ``(B, bins ** 3)`` looked up at the frames' joint bins
    (``index`` ``(B, H, W)`` when already quantised: the frames' colours are then not read, nor checked),
    ``(B, 1, H, W)`` in [0, 1] (differentiable in the table)."""
    check_field(frames, "frames", values=index is None)
    index = (quantize_field(frames, bins) if index is None else index).flatten(1)
    return table.gather(1, index).view(frames.shape[0], 1, *frames.shape[-2:])


class TargetColorModel:
    """One object's colour model (the ``fusion.target`` section): learnt on a box, blended with each confident
    estimate's, and the frame's target map from it.

    Example:
        >>> frames = torch.zeros(1, 3, 20, 20); frames[:, 0, 5:15, 5:15] = 1.0
        >>> model = TargetColorModel()
        >>> model.fit(frames, torch.tensor([5.0, 5.0, 10.0, 10.0]))
        >>> probability = model.map(frames)
        >>> float(probability[0, 0, 10, 10]), float(probability[0, 0, 0, 0])
        (1.0, 0.0)
    """

    def __init__(self, config=None) -> None:
        self.config = check_section(TargetConfig() if config is None else config, "fusion.target")
        self.table: torch.Tensor | None = None  # (1, bins ** 3)
        self.distractor_table: torch.Tensor | None = None  # (1, bins ** 3), with distractors: true
        self._quantized: tuple[torch.Tensor, torch.Tensor] | None = None  # (frame, its bins): map, then update
        self._mapped: tuple | None = None  # (frame, table, distractor table, map): the frame's map, asked twice

    def fit(self, frame: torch.Tensor, box: torch.Tensor) -> None:
        """Learn the model on ``frame`` ``(1, 3, H, W)`` and ``box`` ``(4,)`` afresh (a new object)."""
        table, has_surround = self._table(frame, box)
        self.table = table if bool(has_surround.all()) else None
        self.distractor_table = self.table  # DAT starts both from the surround's
        if self.table is None:
            log.warning("fusion.target: the box %s fills the frame (no surround to learn against): this object "
                        "keeps the paper's F until a confident estimate has a surround", box.tolist())

    def update(self, frame: torch.Tensor, box: torch.Tensor, look_alikes: torch.Tensor | None = None) -> None:
        """Blend in the model of a confident estimate ``box`` on ``frame`` at ``update``; with ``distractors``,
        the object-vs-distractor table learns from ``look_alikes`` ``(M, 4)`` where there are any (else from
        the surround's, as DAT's does)."""
        if self.table is None:
            self.fit(frame, box)
            return
        table, has_surround = self._table(frame, box)
        if not bool(has_surround.all()):
            return
        rate = self.config.update
        self.table = (1 - rate) * self.table + rate * table
        if self.config.distractors:
            if look_alikes is not None and len(look_alikes):
                table = object_distractor_likelihood(frame, box.reshape(4).to(frame.device),
                                                     look_alikes.to(frame.device), self.config.bins,
                                                     self._bins(frame))
            self.distractor_table = (1 - rate) * self.distractor_table + rate * table

    def map(self, frame: torch.Tensor) -> torch.Tensor | None:
        """The target map ``(1, 1, H, W)`` of ``frame``; None without a model (a box with no surround)."""
        if self.table is None:
            return None
        key = (frame, self.table, self.distractor_table)
        if self._mapped is None or any(a is not b for a, b in zip(self._mapped[:3], key)):
            table = self.table
            if self.config.distractors:
                table = 0.5 * (table + self.distractor_table)
            self._mapped = (*key, target_probability_map(frame, table.to(frame), self.config.bins, self._bins(frame)))
        return self._mapped[3]

    def know_bins(self, frame: torch.Tensor, index: torch.Tensor) -> None:
        """Take ``index`` ``(1, H, W)``, ``quantize_field(frame, config.bins)`` made elsewhere (the frame read
        ahead), as ``frame``'s joint bins: its map and the model's update on it do not quantise it again."""
        self._quantized = (frame, index)

    def _bins(self, frame: torch.Tensor) -> torch.Tensor:
        """The frame's joint bins, quantised once for the frame's map and its update."""
        if self._quantized is None or self._quantized[0] is not frame:
            self._quantized = (frame, quantize_field(frame, self.config.bins))
        return self._quantized[1]

    def _table(self, frame: torch.Tensor, box: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        return object_surround_likelihood(frame, box.reshape(1, 4).to(frame.device), self.config.bins,
                                          self.config.surround, self._bins(frame))
