"""Attention (PAPER.md "Idea" and section 7): one object's attention from establishing to shifting.

* Pure checks: :func:`attention_check` (is the held object still there), :func:`pop_out` (does a new one
  stand out), :func:`suppress_boxes` (where other objects already hold the map), :func:`fraction_inside`.
* :class:`ObjectAttention`: one object's state machine over the phases ``establishing`` (a track starts: the
  given box or the detection), ``following`` (the filter), ``shifting`` (the held object was lost and
  attention moved to another) and ``searching`` (nothing is held; the detection is retried next frame),
  with the events ``established``, ``lost`` (with the reason), ``shifted`` / ``reacquired``, ``searching``.
* :data:`SHIFT_POLICIES`: what a lost object does (``attention.shift``): one class each.
* :class:`SceneCut`: a cut loses every object at once.

The tracker hands each object a :class:`FrameView` per frame: the frame, its fused map, the boxes the other
objects hold, and the factories of the detection and of the particle score; a filter factory builds the
particle filter on a box. Boxes are ``(x, y, w, h)`` pixels; maps ``(B, C, H, W)``.
"""

from __future__ import annotations

import functools
import logging
import math
from abc import ABC, abstractmethod
from collections import deque
from collections.abc import Callable
from dataclasses import replace

import torch
import torch.nn.functional as F

from saltorch.boxes import iou
from saltorch.config import Config
from saltorch.saliency.detection import SalientObjectDetector
from saltorch.saliency.features.integral import box_sum, integral_image
from saltorch.tracking.cores import Beside
from saltorch.tracking.filter import box_sides, clamp_boxes, resize_boxes
from saltorch.tracking.scale_filter import ScaleFilter
from saltorch.tracking.target import TargetColorModel
from saltorch.tracking.template import CorrelationTemplate, TemplateResponse, move_to_modes, peak_proposals

__all__ = [
    "ESTABLISHING",
    "FOLLOWING",
    "PHASES",
    "SEARCHING",
    "SHIFTING",
    "SHIFT_POLICIES",
    "FrameView",
    "NeverShift",
    "ObjectAttention",
    "Redetect",
    "SceneCut",
    "ShiftPolicy",
    "SpreadParticles",
    "attention_check",
    "confidence_check",
    "fraction_inside",
    "look_alikes",
    "pop_out",
    "running_maximum",
    "strongest_places",
    "suppress_boxes",
]

LEFT_FRAME, SALIENCY_DROPPED, WEIGHTS_COLLAPSED = "left_frame", "saliency_dropped", "weights_collapsed"
LOW_CONFIDENCE = "low_confidence"
SCENE_CUT = "scene_cut"
ESTABLISHING, FOLLOWING, SHIFTING, SEARCHING = "establishing", "following", "shifting", "searching"
PHASES = (ESTABLISHING, FOLLOWING, SHIFTING, SEARCHING)

log = logging.getLogger(__name__)


def fraction_inside(boxes: torch.Tensor, frame_size: tuple[int, int]) -> torch.Tensor:
    """The fraction of each box's area inside the frame: ``(..., 4) -> (...)`` (0 for an empty box)."""
    height, width = frame_size
    x0, y0 = boxes[..., 0], boxes[..., 1]
    x1, y1 = x0 + boxes[..., 2], y0 + boxes[..., 3]
    inside_w = (x1.clamp(0, width) - x0.clamp(0, width)).clamp(min=0)
    inside_h = (y1.clamp(0, height) - y0.clamp(0, height)).clamp(min=0)
    area = boxes[..., 2] * boxes[..., 3]
    return torch.where(area > 0, inside_w * inside_h / area.clamp(min=1e-12), torch.zeros_like(area))


def suppress_boxes(maps: torch.Tensor, boxes: torch.Tensor, enlarge: float = 1.0) -> torch.Tensor:
    """Zero ``maps`` ``(B, C, H, W)`` inside every box of ``boxes`` ``(M, 4)`` grown about its centre by
    ``enlarge``: the pixels another filter already holds. A pixel the box covers in part keeps the part it does
    not cover, so the map changes continuously with the boxes (a hard in/out test let float noise in a box
    flip whole pixel rows from frame to frame)."""
    if boxes.numel() == 0:
        return maps
    height, width = maps.shape[-2:]
    boxes = boxes.to(maps.device, maps.dtype).view(-1, 4)
    center, size = boxes[:, :2] + boxes[:, 2:] / 2, boxes[:, 2:] * enlarge
    low, high = center - size / 2, center + size / 2

    def coverage(count: int, axis: int) -> torch.Tensor:  # (M, count): the part of each pixel inside
        start = torch.arange(count, device=maps.device, dtype=maps.dtype)
        return (torch.minimum(start + 1, high[:, axis : axis + 1]) - torch.maximum(start, low[:, axis : axis + 1])).clamp(0, 1)

    covered = coverage(height, 1)[:, :, None] * coverage(width, 0)[:, None, :]  # (M, H, W)
    return maps * (1 - covered).prod(dim=0)


def pop_out(saliency: torch.Tensor, box: torch.Tensor) -> float:
    """How much a box stands out: the mean saliency inside ``box`` ``(4,)`` over the mean of the whole map
    ``(1, 1, H, W)`` (1: no more salient than the frame on average; 0 for an empty map)."""
    mean = saliency.mean()
    if mean <= 0:
        return 0.0
    inside = box_sum(integral_image(saliency), box.view(1, 1, 4).double())[0, 0, 0]
    area = fraction_inside(box, saliency.shape[-2:]) * box[2] * box[3]
    return float(inside / area.clamp(min=1.0) / mean)


def attention_check(
    value: float, best: float, inside: float, level: float, low_frames: int, settings
) -> tuple[str | None, int]:
    """Is the held object still there? (PAPER.md section 7, the flow chart's "salient object exists?")

    Args:
        value: F (eq. 12) of the estimate on this frame; best: the largest F over the particles.
        inside: the fraction of the estimate inside the frame; level: the running level of F.
        low_frames: how many frames in a row the estimate was already under ``drop_ratio * level``.
        settings: the ``attention`` config section.

    (Under ``attention.shift: none`` it is not asked: :class:`NeverShift` never lets go.)

    Returns:
        ``(reason, low_frames)``: the reason it is lost (``left_frame``, ``weights_collapsed``,
        ``saliency_dropped``) or ``None``, and the updated count.
    """
    if inside < settings.min_inside:
        return LEFT_FRAME, 0
    if not math.isfinite(level):  # the first frame followed sets the level
        return None, 0
    floor = settings.drop_ratio * level
    # one low frame is not a loss: the per-frame normalisation and the adaptive weights make F jitter
    low_frames = low_frames + 1 if value < floor else 0
    if low_frames < settings.patience:
        return None, low_frames
    # no particle encloses anything as salient: the weights have nothing left to collapse onto
    return (WEIGHTS_COLLAPSED if best < floor else SALIENCY_DROPPED), 0


def confidence_check(confident: bool, inside: float, low_frames: int, settings) -> tuple[str | None, int]:
    """Is the held object still there, by its template's confidence (``attention.confidence: template``)?
    Lost when its box leaves the frame (under ``min_inside`` inside) or after ``patience`` frames in a row
    the template is not confident of (``template.peak_ratio``, ``apce_ratio``): ``(reason or None,
    low_frames)`` as :func:`attention_check`."""
    if inside < settings.min_inside:
        return LEFT_FRAME, 0
    low_frames = 0 if confident else low_frames + 1
    if low_frames < settings.patience:
        return None, low_frames
    return LOW_CONFIDENCE, 0


def strongest_places(saliency: torch.Tensor, size: torch.Tensor, count: int = 4,
                     allowed: Callable[[torch.Tensor], torch.Tensor] | None = None) -> torch.Tensor:
    """The centres ``(count', 2)`` (``(x, y)`` pixels, count' <= count) of the ``count`` windows of ``size``
    ``(w, h)`` holding the most of ``saliency`` ``(1, 1, H, W)``, no two closer than a window: where a lost
    object is looked for first. ``allowed``: a test of window centres, ``(M, 2) -> (M,)`` bool (the
    re-detection's gate, :func:`within_gate`); only the windows it passes are chosen.

    Example:
        >>> saliency = torch.zeros(1, 1, 40, 60); saliency[..., 5:15, 40:50] = 1.0; saliency[..., 25:35, 5:15] = 0.5
        >>> strongest_places(saliency, torch.tensor([10.0, 10.0]), count=2).tolist()
        [[45.0, 10.0], [10.0, 30.0]]
    """
    height, width = saliency.shape[-2:]
    w = max(1, min(width, int(round(float(size[0])))))
    h = max(1, min(height, int(round(float(size[1])))))
    table = integral_image(saliency)  # window sums in O(H W), whatever the window's size
    sums = (table[..., h:, w:] - table[..., :-h, w:] - table[..., h:, :-w] + table[..., :-h, :-w]) / (h * w)
    # a window's neighbourhood maximum, separably (a rectangle's max is the max of its rows' maxima)
    peaks = sums == running_maximum(running_maximum(sums, w // 2, dim=-1), h // 2, dim=-2)
    values = torch.where(peaks, sums, torch.full_like(sums, -1.0)).flatten()
    columns = sums.shape[-1]
    if allowed is not None:  # tested at the peaks alone: a few of the windows
        index = peaks.flatten().nonzero()[:, 0]
        centers = torch.stack([index % columns + w / 2, index // columns + h / 2], dim=1).to(saliency.dtype)
        values[index[~allowed(centers)]] = -1.0
    order = values.argsort(descending=True)[: 16 * count]  # a flat plateau is all peaks: look no further
    chosen: list[torch.Tensor] = []
    for index in order.tolist():
        if float(values[index]) <= 0 or len(chosen) == count:
            break
        center = torch.tensor([index % columns + w / 2, index // columns + h / 2], dtype=saliency.dtype,
                              device=saliency.device)
        if all(((center - other).abs() >= torch.tensor([w, h], device=center.device)).any() for other in chosen):
            chosen.append(center)
    if not chosen:
        return saliency.new_zeros(0, 2)
    return torch.stack(chosen)


def within_gate(centers: torch.Tensor, boxes: torch.Tensor, noise: torch.Tensor, frames: int,
                gate: float, scale_of: Callable[[torch.Tensor], torch.Tensor] = box_sides) -> torch.Tensor:
    """Which of ``centers`` ``(M, 2)`` (``(x, y)`` pixels) lie within ``gate`` standard deviations of the centre
    of any of ``boxes`` ``(K, 4)``, ``frames`` steps of a random walk from it: ``(M,)`` bool. ``noise`` ``(2,)``
    is one step's deviation in x and y as fractions of the box's width and height (eq. 15's; of ``scale_of``
    the box, the walk's :data:`~saltorch.tracking.filter.WALK_SCALES`); after ``k``
    independent steps it is ``sqrt(k)`` times that. The distance is the Mahalanobis distance under that walk, so
    ``gate`` = 3.03 keeps 99 % of where the walk puts the target (chi-square, 2 degrees of freedom).

    Example:
        >>> lost = torch.tensor([[0.0, 0.0, 10.0, 20.0]])  # centre (5, 10)
        >>> centers = torch.tensor([[5.0, 10.0], [20.0, 10.0], [5.0, 40.0], [35.0, 10.0]])
        >>> within_gate(centers, lost, torch.tensor([0.25, 0.25]), frames=4, gate=3.0).tolist()  # sigma (5, 10)
        [True, True, True, False]
    """
    boxes = boxes.to(centers)
    spread = noise.to(centers) * scale_of(boxes)[:, :2] * math.sqrt(frames)  # (K, 2)
    offsets = centers[:, None] - (boxes[:, :2] + boxes[:, 2:] / 2)[None]  # (M, K, 2)
    # a walk that leaves an axis still (noise 0) reaches along it only the origin itself (0 / 0 counts as 0)
    scaled = torch.where(offsets == 0, torch.zeros_like(offsets), offsets / spread[None])
    return (scaled.norm(dim=-1) <= gate).any(dim=1)


def running_maximum(values: torch.Tensor, radius: int, dim: int = -1) -> torch.Tensor:
    """The maximum of ``values`` over the ``2 radius + 1`` entries centred on each along ``dim`` (outside the
    tensor counts as -inf), the same shape: ``max_pool`` with stride 1, in ``O(log radius)`` tensor maxima
    instead of ``O(radius)`` comparisons per entry (a window's maximum is that of two overlapping spans of a
    power of two, each built by doubling the last).

    Example:
        >>> running_maximum(torch.tensor([3.0, 1.0, 0.0, 0.0, 5.0, 0.0, 2.0]), 1).tolist()
        [3.0, 3.0, 1.0, 5.0, 5.0, 5.0, 2.0]
    """
    if radius < 0:
        raise ValueError(f"radius: expected >= 0, got {radius}")
    if radius == 0:
        return values
    values = values.movedim(dim, -1)
    length, width = values.shape[-1], 2 * radius + 1
    span, covered = F.pad(values, (radius, radius), value=-math.inf), 1
    while 2 * covered <= width:  # span[i] = max(padded[i : i + covered])
        span = torch.maximum(span[..., :-covered], span[..., covered:])
        covered *= 2
    start = width - covered
    return torch.maximum(span[..., :length], span[..., start : start + length]).movedim(-1, dim)


def look_alikes(probability: torch.Tensor, box: torch.Tensor, ratio: float = 0.5, padding: float = 2.0,
                count: int = 4) -> torch.Tensor:
    """DAT's distractors: up to ``count`` windows of ``box``'s size ``(M, 4)`` in its search region (the box
    grown by ``padding`` times its longer side, clipped to the frame) whose mean of ``probability`` ``(1, 1, H,
    W)`` is at least ``ratio`` of the box's own, none within a window of the box or of each other.

    Example:
        >>> probability = torch.zeros(1, 1, 40, 80)
        >>> probability[..., 10:20, 30:40] = 1.0  # the target
        >>> probability[..., 10:20, 50:60] = 0.8  # a look-alike beside it
        >>> probability[..., 25:35, 10:20] = 0.3  # too weak
        >>> look_alikes(probability, torch.tensor([30.0, 10, 10, 10]), padding=4.0).tolist()  # 20 px around
        [[50.0, 10.0, 10.0, 10.0]]
        >>> look_alikes(probability, torch.tensor([30.0, 10, 10, 10])).tolist()  # DAT's 10 px: out of reach
        []
    """
    height, width = probability.shape[-2:]
    x, y, w, h = (float(v) for v in box)
    grow = padding * max(w, h) / 2
    x0, y0 = max(0, int(x - grow)), max(0, int(y - grow))
    x1, y1 = min(width, int(math.ceil(x + w + grow))), min(height, int(math.ceil(y + h + grow)))
    region = probability[..., y0:y1, x0:x1]
    size = torch.tensor([w, h])
    own = _window_mean(probability, box)
    found = []
    if own > 0 and region.numel():
        offset = torch.tensor([x0, y0], dtype=probability.dtype)
        centers = strongest_places(region, size, count=count + 1).cpu() + offset
        target_center = torch.tensor([x + w / 2, y + h / 2], dtype=probability.dtype)
        for center in centers:
            if bool(((center - target_center).abs() < size.to(center)).all()):
                continue  # the target itself
            window = torch.cat([center - size.to(center) / 2, size.to(center)])
            if _window_mean(probability, window) >= ratio * own:
                found.append(window)
    if not found:
        return probability.new_zeros(0, 4)
    return torch.stack(found[:count]).to(probability)


def _window_mean(saliency: torch.Tensor, box: torch.Tensor) -> float:
    """The mean of ``saliency`` ``(1, 1, H, W)`` over the pixels whose centre is in ``box`` (0 where none is)."""
    height, width = saliency.shape[-2:]
    x, y, w, h = (float(v) for v in box)
    columns = slice(max(0, math.ceil(x - 0.5)), min(width, math.ceil(x + w - 0.5)))
    rows = slice(max(0, math.ceil(y - 0.5)), min(height, math.ceil(y + h - 0.5)))
    window = saliency[0, 0, rows, columns]
    return float(window.mean()) if window.numel() else 0.0


# -- one object's attention -----------------------------------------------------------------------------
Step = tuple[torch.Tensor, float, str]  # an object's box (4,), its eq. 12 score and its phase on a frame


class FrameView:
    """What one frame offers an object's attention.

    ``frame`` ``(1, 3, H, W)``; ``fused`` ``(1, 1, H, W)`` the frame's fused map (given as the map, or as a
    function computing it on first use: a tracker on the target map alone asks for it only to detect);
    ``others`` ``(M, 4)`` the boxes the other objects hold (``None``: none); ``index`` the 0-based frame
    number (for events); ``detect(suppress) -> (4,)`` the detection on this frame with the boxes ``suppress``
    zeroed (NaN where nothing is salient); ``scorer(saliency, previous_box, previous_histogram,
    template=None)`` the particle score on this frame (a :class:`~saltorch.tracking.likelihood.RegionScorer`;
    ``template``: the object's correlation-filter response, beyond the paper); ``color_bins`` ``(1, H, W)``: the
    frame's joint bins at ``fusion.target.bins`` where they were made ahead (None: the colour model makes them).
    """

    def __init__(self, frame: torch.Tensor, fused: torch.Tensor | Callable[[], torch.Tensor],
                 others: torch.Tensor | None, index: int, detect: Callable[[torch.Tensor | None], torch.Tensor],
                 scorer: Callable[..., object], color_bins: torch.Tensor | None = None) -> None:
        self.frame, self._fused, self.others, self.index = frame, fused, others, index
        self.detect, self.scorer, self.color_bins = detect, scorer, color_bins

    @property
    def fused(self) -> torch.Tensor:
        if callable(self._fused):
            self._fused = self._fused()
        return self._fused

    @property
    def size(self) -> tuple[int, int]:
        return tuple(self.frame.shape[-2:])


class ObjectAttention:
    """One object's attention: its particle filter, what the next frame compares with, and its phase.

    Args:
        id: the object's number (0: the primary track).
        new_filter: ``new_filter(box (4,), frame_size) -> ParticleFilter`` started on a box.
        config: the :class:`~saltorch.config.Config` (``None``: the defaults); it reads ``attention``,
            ``tracker.min_size``, and, beyond the paper, ``fusion.target`` (the target's colour map mixed into
            its map), ``likelihood.reference`` (eq. 14's colour reference), ``tracker.speed_noise_gain``
            (the walk widened to the recent speed) and the ``template`` section (the object's correlation
            filter: ``likelihood.template_gain`` puts its response into the particle score, ``template.scales``
            searches the size, ``attention.confidence: template`` reads the object's confidence from it).

    The other objects' boxes are zeroed in its map, grown by ``attention.suppress_enlarge``.

    :meth:`on_frame` is the whole per-frame policy: establish (no filter), or follow then check; a lost
    object goes to its :class:`ShiftPolicy` (``attention.shift``, from :data:`SHIFT_POLICIES`). With
    ``attention.confidence: template`` a frame the template is not confident of (LMCF's test,
    :meth:`~saltorch.tracking.template.CorrelationTemplate.judge`) changes no model (an occlusion must not become the
    target); after ``attention.patience`` such frames, or once its box left the frame, the object is lost and
    searched for as itself (:meth:`search_known`) while its filter keeps following with the models frozen:
    found again in place or at one of the strongest places of its map, it is re-acquired with its models; a
    target that left the frame and is not back within ``attention.search_frames`` frames is gone for good, and
    the policy shifts attention to a new salient object.
    """

    def __init__(self, id: int, new_filter: Callable, config: Config | None = None) -> None:
        config = Config() if config is None else config
        self.id, self.new_filter, self.settings = id, new_filter, config.attention
        self.min_size = float(config.tracker.min_size)
        self.policy: ShiftPolicy = SHIFT_POLICIES[self.settings.shift]()
        self.target = TargetColorModel(config.fusion.target) if config.fusion.target.mix > 0 else None
        self.mix = config.fusion.target.mix
        self.reference, self.reference_rate = config.likelihood.reference, config.likelihood.reference_rate
        self.speed_gain, self.max_noise = config.tracker.speed_noise_gain, config.tracker.max_motion_noise
        self.template_gain = config.likelihood.template_gain
        self.by_template = self.settings.confidence == "template"
        uses_template = self.template_gain > 0 or config.template.scales > 1 or self.by_template
        self.template = CorrelationTemplate(config.template) if uses_template else None
        # DSST's scale filter searches the size in place of the template's windows (template.scale_search)
        dsst = self.template is not None and config.template.scales > 1 and config.template.scale_search == "dsst"
        self.scale_filter = ScaleFilter(config.template) if dsst else None
        self.proposals, self.proposal_spread = config.template.proposals, config.template.proposal_spread
        self.mode_reach = config.template.mode_reach
        self.displacement_frames = config.likelihood.displacement_frames
        self.segmenter = None  # the CRF on the target map, for the search of a lost known target
        if self.by_template and self.settings.redetect == "crf":
            self.segmenter = SalientObjectDetector(replace(config.detection, method="crf"), single_component=True)
        self.missing: int | None = None  # frames the lost known target has been searched for (None: not lost)
        self.left = False  # the lost target left the frame (not only the template's confidence)
        self.speed = 0.0  # running mean of the estimate's move, in box sizes per frame
        self.filter = None
        # the template's update at the last confident frame, on the spare core: it may run on into this frame
        # until the template's models are read (:meth:`models_ready`)
        self.learning: Beside | None = None
        self.box: torch.Tensor | None = None  # (4,) the last estimate, on the device
        self.histogram: torch.Tensor | None = None  # (1, K) eq. 14's colour reference
        self.level = math.nan  # running level of F(estimate)
        self.low_frames = 0
        self.held = False  # has held an object before: a new one is a shift
        self.lost_box: torch.Tensor | None = None  # the box held when it was lost
        self.report: torch.Tensor | None = None  # the box reported while searching (the last one held)
        self.settling = 0  # frames left after a shift in which the detection may still refine the box

    @property
    def holds(self) -> bool:
        """Whether it holds an object (has a filter) on this frame."""
        return self.filter is not None

    def on_frame(self, view: FrameView, events: list[dict], start: torch.Tensor | None = None,
                 starting: bool = False) -> Step:
        """This object on one frame: its box, score and phase; events are appended to ``events``.
        ``starting`` (the tracker's first frame): establish on ``start`` or on the detection."""
        if self.target is not None and view.color_bins is not None:
            self.target.know_bins(view.frame, view.color_bins)
        if starting or not self.holds:
            self.models_ready()
            return self.establish(view, start, events)
        return self.follow(view, events)

    def models_ready(self) -> None:
        """Wait for the template's update (:attr:`learning`) where one still runs; its exception is raised
        here."""
        learning, self.learning = self.learning, None
        if learning is not None:
            learning.result()

    def lose(self, view: FrameView, reason: str, events: list[dict]) -> None:
        """The held object is gone (e.g. a scene cut): drop the filter, keep reporting the last box."""
        events.append(self.event(view, "lost", reason=reason, box=self.box))
        self.lost_box, self.report, self.filter, self.box = self.box, self.box, None, None
        self.missing = None

    # -- the phases ----------------------------------------------------------------------------------------
    def establish(self, view: FrameView, box: torch.Tensor | None, events: list[dict]) -> Step:
        """Start on ``box`` or on the detection; its box, score and phase."""
        mine = self.own_map(view)
        detected = box is None
        if detected:
            box = view.detect(view.others)
        box = torch.as_tensor(box, dtype=torch.float32, device=view.frame.device).reshape(4)
        if not detected and not torch.isfinite(box).all():
            raise ValueError(f"box: expected a finite start box (x, y, w, h), got {box.tolist()}")
        if not detected and (box[2:] < self.min_size).any():
            log.warning("start box %s is smaller than tracker.min_size = %g: grown to it", box.tolist(), self.min_size)
        empty = detected and (not torch.isfinite(box).all() or (box[2:] <= 0).any())
        # after a loss, and for every object but the first, a new object must stand out (with per-frame
        # normalisation a frame of background alone still has a "most salient" region) and be more than a
        # fragment (one entering the frame)
        if not empty and detected and (self.held or self.id > 0):
            height, width = view.size
            empty = (
                pop_out(mine, box) < self.settings.min_contrast
                or float(box[2] * box[3]) < self.settings.min_area * height * width
            )
        if empty:
            if self.report is None:
                events.append(self.event(view, SEARCHING, reason="nothing salient"))
            self.report = self.report if self.report is not None else _whole_frame(view)
            self.filter, self.box = None, None
            return self.report, 0.0, SEARCHING
        box, score = self.restart(view, box, mine)
        # the level starts on the first frame followed: this frame's map may be fused with other weights
        self.level, self.low_frames = math.nan, 0
        if self.held:
            again = self.lost_box is not None and iou(box, self.lost_box).item() > 0.5
            events.append(self.event(view, "reacquired" if again else "shifted", box=box))
            phase = SHIFTING
            self.settling = self.settings.settle_frames if detected else 0
        else:
            events.append(self.event(view, "established", box=box))
            phase = ESTABLISHING
        self.held, self.report = True, None
        return box, score, phase

    def follow(self, view: FrameView, events: list[dict]) -> Step:
        """One filter step of the held object, then the attention check."""
        if self.settling > 0:
            self.models_ready()
            settled = self.settle(view)
            if settled is not None:
                return settled
        mine = self.own_map(view)
        expected = self.expected_box()
        response = None
        if self.template is not None:
            # the window's spectrum reads no model: made while the last frame's update may still run
            spectrum = self.template.window_spectrum(view.frame, expected)
            self.models_ready()
            response = self.template.respond(view.frame, expected, spectrum=spectrum)
        confident = not self.by_template or self.template.judge(response)
        scorer = self.scorer(view, mine, template=response if self.template_gain > 0 else None,
                             displacement=not confident or self.displacement_frames == "every")
        proposals = None
        if response is not None and self.proposals > 0:
            proposals = functools.partial(peak_proposals, response, self.box.view(1, 4), self.proposals,
                                          self.proposal_spread, self.filter.generator)
        move = None
        if response is not None and self.mode_reach > 0:
            move = functools.partial(move_to_modes, response, box=expected.view(1, 4), reach=self.mode_reach)
        box = self.filter.step(scorer, proposals, move)[0]
        scores = scorer.object_scores(torch.cat([box.view(1, 1, 4), self.filter.particles], 1))
        value, best = scores[0, 0].item(), scores[0, 1:].max().item()
        settings = self.settings
        if self.template is not None and self.template.searches_size(confident):
            box = self.rescale(view, box)
        if not confident and self.template is not None:  # only a translation filter learns from a doubted frame
            self.template.update(view.frame, box, mine, confident=False)
        if self.missing is not None:
            return self.search_known(view, events, box, value, confident, mine, scorer)
        reason = None
        if self.policy.lets_go:
            inside = fraction_inside(box, view.size).item()
            if self.by_template:
                reason, self.low_frames = confidence_check(confident, inside, self.low_frames, settings)
            else:
                reason, self.low_frames = attention_check(value, best, inside, self.level, self.low_frames, settings)
        if reason is None:
            if not math.isfinite(self.level):
                self.level = value
            elif value >= settings.drop_ratio * self.level:
                self.level = settings.momentum * self.level + (1 - settings.momentum) * value
            if confident:
                self.adapt(view, box, mine, then=lambda: self.remember(box, scorer))
            else:  # occluded: follow, but learn nothing from what covers the object
                self.box = box
            return box, value, SHIFTING if self.settling > 0 else FOLLOWING
        events.append(self.event(view, "lost", reason=reason, box=box))
        if self.by_template:
            self.lost_box, self.box, self.missing, self.left = box, box, 0, reason == LEFT_FRAME
            return box, value, SEARCHING
        self.lost_box = box
        return self.policy.shift(self, view, mine, box, events)

    def expected_box(self) -> torch.Tensor:
        """Where the filter expects the object this frame: the last box, moved by its motion model's drift
        (``tracker.motion``; zero in eq. 15's walk). The template's window is searched there."""
        drift = self.filter.drift()[0].to(self.box)
        return torch.cat([self.box[:2] + drift, self.box[2:]])

    def settle(self, view: FrameView) -> Step | None:
        """Just after a shift the new object may still be entering the frame, and the filter, built to follow
        a box, barely changes its size: while settling, a detection that overlaps the box and is larger
        restarts the filter on it. ``None`` when there is none (the filter steps as usual)."""
        self.settling -= 1
        box = view.detect(view.others)
        if not torch.isfinite(box).all() or iou(box, self.box).item() <= 0.1:
            return None
        if box[2] * box[3] <= self.box[2] * self.box[3]:  # not more of the object than the box holds
            return None
        mine = self.own_map(view)
        if pop_out(mine, box) < self.settings.min_contrast:
            return None
        box, score = self.restart(view, box, mine)
        return box, score, SHIFTING

    # -- parts -----------------------------------------------------------------------------------------------
    def restart(self, view: FrameView, box: torch.Tensor, mine: torch.Tensor,
                known: bool = False) -> tuple[torch.Tensor, float]:
        """A new filter on ``box`` (clamped to the frame and the minimum size): the box and its F. ``known``:
        the lost object found again, whose models (colour, template, eq. 14's reference) are kept."""
        box = clamp_boxes(box, view.size, self.min_size)
        self.filter = self.new_filter(box, view.size)
        self.speed = 0.0
        self.missing = None
        if not known:  # a new object: no reference, no models yet
            self.histogram = None
            if self.target is not None:
                self.target.fit(view.frame, box)
            mine = self.own_map(view)
            if self.template is not None:  # CSR-DCF's reliable cells, with reliability: map, are the map's
                self.template.fit(view.frame, box, mine)
            if self.scale_filter is not None:
                self.scale_filter.fit(view.frame, box)
        scorer = self.scorer(view, mine, coherent=False)
        if known:  # eq. 14's reference is the target's own: only the box moves
            self.box = box
        else:
            self.remember(box, scorer)
        return box, scorer.object_scores(box.view(1, 1, 4)).item()

    def adapt(self, view: FrameView, box: torch.Tensor, mine: torch.Tensor,
              then: Callable[[], None] | None = None) -> None:
        """After a confident estimate (the object is still there): blend the target model with its box (and,
        with ``fusion.target.distractors``, with the look-alikes its map shows near it), the template with its
        window (``mine``, the object's map the frame was tracked on, gives CSR-DCF's reliable cells), and
        widen the walk to the recent speed (``tracker.speed_noise_gain``; all beyond the paper, off by
        default). ``then``: more of the frame's work that reads none of the template's models (the box's
        histogram, :meth:`remember`), done beside its update."""
        if self.speed_gain > 0 and self.box is not None:  # before ``then`` moves the box
            size = self.box[2:].clamp(min=1.0)
            moved = float(((box[:2] - self.box[:2]) / size).norm())
            self.speed = 0.5 * self.speed + 0.5 * moved  # the last few frames' speed
            base = self.filter.base_noise[:2]
            widened = torch.full_like(base, self.speed_gain * self.speed)
            self.filter.noise[:2] = torch.maximum(widened, base).clamp(max=self.max_noise)

        def colour() -> None:
            if self.target is not None:
                settings = self.target.config
                found = None
                if settings.distractors:
                    probability = self.target.map(view.frame)
                    if probability is not None:
                        found = look_alikes(probability, box, settings.distractor_ratio, settings.search_padding)
                self.target.update(view.frame, box, found)
            if then is not None:
                then()

        def window() -> None:
            self.template.update(view.frame, box, mine)
            if self.scale_filter is not None:
                self.scale_filter.update(view.frame, box)

        if self.template is None:
            colour()
            return
        # the template's update (a window cropped, described and transformed, where the size found is not a
        # searched window's) shares nothing with the colour model's: on a spare core, the two at once, and the
        # update may run on until the next frame's window has been made (:meth:`follow`)
        self.learning = Beside(window)
        colour()

    def scorer(self, view: FrameView, mine: torch.Tensor, coherent: bool = True,
               template: TemplateResponse | None = None, displacement: bool = True):
        """The particle score of this frame against the last estimate and its histogram (``coherent=False``:
        no temporal coherence, for a new filter or particles spread over the frame; ``displacement=False``:
        the histogram's alone, eq. 14's displacement left out), with the template's ``template`` response as a
        term where given."""
        previous_box = self.box if coherent and displacement and self.box is not None else None
        histogram = self.histogram if coherent else None
        if template is None:  # a scorer written for the paper's terms alone takes three arguments
            return view.scorer(mine, previous_box, histogram)
        return view.scorer(mine, previous_box, histogram, template=template)

    def rescale(self, view: FrameView, box: torch.Tensor) -> torch.Tensor:
        """The scale step: ``box`` and every particle resized about their centres by the factor whose window
        the template answers most strongly (or, ``template.scale_search: dsst``, whose size DSST's scale filter
        does)."""
        if self.scale_filter is not None:
            factor, _ = self.scale_filter.search(view.frame, box)
        else:
            factor, _ = self.template.search_scale(view.frame, box)
        if factor == 1.0:
            return box
        self.filter.particles = clamp_boxes(resize_boxes(self.filter.particles, factor), view.size, self.min_size)
        return clamp_boxes(resize_boxes(box, factor), view.size, self.min_size)

    def search_known(self, view: FrameView, events: list[dict], box: torch.Tensor, value: float, confident: bool,
                     mine: torch.Tensor, scorer) -> Step:
        """One frame of the lost target searched for as itself, after its filter's step to ``box`` (F
        ``value``; ``confident``: the template's test of that step). Held again in place (confident, inside the
        frame), or found at the strongest places of its map or where it was lost (LMCF's test on the template's
        best window there; with ``attention.reacquire_gate``, only at places within that many deviations of the
        filter's walk since the loss of where it was lost or of ``box``, the strongest chosen over the frame or,
        ``attention.reacquire_places: gate``, among those inside the gate; with ``attention.search_followed``,
        at ``box`` too): re-acquired, its models kept. Gone from
        the frame for ``attention.search_frames`` frames: the shift policy. Otherwise the filter keeps following,
        learning nothing."""
        self.missing += 1
        if confident and fraction_inside(box, view.size).item() >= self.settings.min_inside:
            self.missing, self.low_frames = None, 0
            self.remember(box, scorer)
            events.append(self.event(view, "reacquired", box=box))
            return box, value, SHIFTING
        size = box[2:]
        gated = None
        if self.settings.reacquire_gate > 0:  # the target stayed where it was lost (occluded) or moved on with
            # the filter, which kept following
            gated = functools.partial(within_gate, boxes=torch.stack([self.lost_box, box]),
                                      noise=self.filter.base_noise[:2], frames=self.missing,
                                      gate=self.settings.reacquire_gate, scale_of=self.filter.walk_scale)
        in_gate = gated if self.settings.reacquire_places == "gate" else None
        candidates = [strongest_places(mine, size, count=4, allowed=in_gate),
                      (self.lost_box[:2] + self.lost_box[2:] / 2).view(1, 2).to(mine)]
        if self.settings.search_followed:  # a place elsewhere must answer above the box followed
            candidates.append((box[:2] + box[2:] / 2).view(1, 2).to(mine))
        if self.segmenter is not None:
            segmented = self.segmenter(mine, view.frame, [1.0])[1][0].to(mine)
            if torch.isfinite(segmented).all():
                candidates.append((segmented[:2] + segmented[2:] / 2).view(1, 2))
        centers = torch.cat(candidates)
        if gated is not None:  # the lost box's centre always passes: centers is never empty
            centers = centers[gated(centers)]
        windows = torch.cat([centers - size.to(centers) / 2, size.to(centers).expand(len(centers), 2)], dim=1)
        found, response = self.template.locate(view.frame, windows)
        if self.template.judge(response, remember=False):
            found, score = self.restart(view, found, mine, known=True)
            self.level, self.low_frames = math.nan, 0
            events.append(self.event(view, "reacquired", box=found))
            return found, score, SHIFTING
        if self.left and self.missing >= self.settings.search_frames:
            self.missing = None  # gone for good: attention moves on
            return self.policy.shift(self, view, mine, box, events)
        self.box = box
        return box, value, SEARCHING

    def remember(self, box: torch.Tensor, scorer) -> None:
        """Keep what the next frame's temporal coherence compares with: the box and its colour histogram."""
        self.box = box
        if scorer.config.histogram_gain <= 0:
            self.histogram = None
            return
        if self.reference == "first" and self.histogram is not None:
            return
        histogram = scorer.histograms(box.view(1, 1, 4).double())[:, 0]
        if self.reference == "running" and self.histogram is not None:
            histogram = (1 - self.reference_rate) * self.histogram + self.reference_rate * histogram
        self.histogram = histogram

    def own_map(self, view: FrameView) -> torch.Tensor:
        """The fused map (with the target map mixed in, ``fusion.target.mix``) with the boxes the other objects
        hold zeroed."""
        target = None if self.target is None else self.target.map(view.frame)
        if target is not None and self.mix >= 1:  # F is not in it (nor computed for it)
            fused = target
        elif target is not None:
            fused = (1 - self.mix) * view.fused + self.mix * target.to(view.fused)
        else:
            fused = view.fused
        if view.others is None:
            return fused
        return suppress_boxes(fused, view.others, self.settings.suppress_enlarge)

    def event(self, view: FrameView, kind: str, **details) -> dict:
        event = {"frame": view.index, "event": kind, "object": self.id}
        for key, value in details.items():
            event[key] = [round(v, 2) for v in value.tolist()] if isinstance(value, torch.Tensor) else value
        log.info("frame %d: object %d %s%s", view.index + 1, self.id, kind,
                 f" ({details['reason']})" if "reason" in details else "")
        return event


def _whole_frame(view: FrameView) -> torch.Tensor:
    height, width = view.size
    return torch.tensor([0.0, 0.0, float(width), float(height)], device=view.frame.device)


# -- what a lost object does: attention.shift ------------------------------------------------------------
class ShiftPolicy(ABC):
    """What an object's attention does once the held object is lost (``attention.shift``).

    A policy is one class in :data:`SHIFT_POLICIES`: :meth:`shift` returns the object's box, score and
    phase on the frame of the loss; ``lets_go = False`` never declares a loss (nor a scene cut).
    """

    lets_go = True

    @abstractmethod
    def shift(self, attention: ObjectAttention, view: FrameView, mine: torch.Tensor, box: torch.Tensor,
              events: list[dict]) -> Step:
        """The object's step on the frame its object was lost (``box``: the estimate that was lost)."""


class Redetect(ShiftPolicy):
    """``redetect``: the detection runs on the frame (the other objects' boxes suppressed) and the filter
    restarts on what stands out; nothing does: the object searches."""

    def shift(self, attention, view, mine, box, events):
        attention.report, attention.filter, attention.box = box, None, None
        return attention.establish(view, None, events)


class SpreadParticles(ShiftPolicy):
    """``filter``: the particles are scattered uniformly over the frame (sizes about the lost box's), so that
    the weights pull the filter onto the most salient object."""

    def shift(self, attention, view, mine, box, events):
        attention.box = box
        self.spread(attention.filter, box, view.size, attention.min_size)
        scorer = attention.scorer(view, mine, coherent=False)
        attention.filter.update(scorer(attention.filter.particles))
        box = attention.filter.estimate()[0]
        attention.remember(box, scorer)
        value = scorer.object_scores(box.view(1, 1, 4)).item()
        attention.level, attention.low_frames = math.nan, 0
        again = iou(box, attention.lost_box).item() > 0.5
        events.append(attention.event(view, "reacquired" if again else "shifted", box=box))
        return box, value, SHIFTING

    @staticmethod
    def spread(filter, box: torch.Tensor, frame_size: tuple[int, int], min_size: float) -> None:
        particles = filter.particles
        height, width = frame_size
        n = particles.shape[1]
        draw = torch.rand((1, n, 4), generator=filter.generator, device=particles.device, dtype=particles.dtype)
        size = box[2:].to(particles) * torch.exp((draw[..., 2:] - 0.5) * 1.0)  # 0.6x .. 1.65x
        corner = draw[..., :2] * torch.tensor([width, height], device=particles.device, dtype=particles.dtype) - size / 2
        filter.particles = clamp_boxes(torch.cat([corner, size], dim=-1), frame_size, min_size)
        filter.weights = torch.full_like(filter.weights, 1.0 / n)


class NeverShift(ShiftPolicy):
    """``none``: attention never lets go of the held object (no loss is declared, so :meth:`shift` only keeps
    following, should a caller report one)."""

    lets_go = False

    def shift(self, attention, view, mine, box, events):
        value = attention.scorer(view, mine).object_scores(box.view(1, 1, 4)).item()
        attention.box = box
        return box, value, FOLLOWING


SHIFT_POLICIES: dict[str, type[ShiftPolicy]] = {
    "redetect": Redetect,
    "filter": SpreadParticles,
    "none": NeverShift,
}


class SceneCut:
    """A scene cut: the frame differs from the previous one by over ``attention.cut_ratio`` times the median
    of the last ``history`` frames' differences (and by at least ``cut_min``); camera motion raises the
    median with it. Every object is then lost at once and re-detected."""

    def __init__(self, settings, history: int = 15) -> None:
        self.settings, self.history = settings, history
        self.changes: deque[float] = deque(maxlen=history)

    def reset(self) -> None:
        self.changes.clear()

    def __call__(self, change: float) -> bool:
        """Whether a frame whose whole-frame mean difference from the previous one is ``change`` (NaN: no
        previous frame) is a cut."""
        settings = self.settings
        if not math.isfinite(change):
            return False
        history = sorted(self.changes)
        self.changes.append(change)
        if not SHIFT_POLICIES[settings.shift].lets_go or settings.cut_ratio <= 0 or len(history) < self.history // 3:
            return False
        median = history[len(history) // 2]
        if change < settings.cut_min or change < settings.cut_ratio * median:
            return False
        self.changes.clear()
        return True
