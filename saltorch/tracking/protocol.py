"""The tracker protocol: what every tracker saltorch runs (its own, the comparison trackers, a user's) says.

A tracker has ``init(frame, box=None) -> TrackStep``, ``step(frame) -> TrackStep`` and
``run(clip, init_box=None, progress=None) -> TrackResult``; frames are ``(3, H, W)`` RGB in [0, 1], boxes
``(x, y, w, h)`` 0-based pixels of the frames it is given (the clip's working size). :class:`Tracker` says it
as a :class:`typing.Protocol`; :func:`track_clip` is the one whole-clip loop, for any tracker with ``init`` and
``step`` (a tracker's ``run`` may be it, as the comparison trackers' is, or a faster one of its own, as
:class:`~saltorch.tracking.tracker.SalientTracker`'s batched run).

A tracker that cannot find the object itself raises :class:`StartBoxRequired` from ``init(frame, None)``.
Every start box goes through :func:`check_start_box` (the one rule: more than :data:`MIN_START_SIDE` px a side
inside the frame, in original pixels), which raises :class:`BadStartBox`.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from typing import Protocol, runtime_checkable

import torch

from saltorch.errors import SaltorchError

__all__ = [
    "MIN_START_SIDE", "BadStartBox", "check_clip_start_box", "check_start_box", "StartBoxRequired", "StepLoop", "TrackResult", "TrackStep", "Tracker", "result_of_steps", "track_clip",
    "track_frames",
]


@dataclass
class TrackStep:
    """What the tracker says of one frame.

    ``box`` ``(4,)``, ``score`` (its eq. 12 F) and ``phase`` are object 0's; ``boxes`` ``(K, 4)``, ``scores``
    ``(K,)`` and ``phases`` every object's. A searching object reports the last box it held (the OTB
    convention for a tracker without a box), or the whole frame before it ever held one, with score 0: boxes
    are never NaN. ``events`` lists what happened on this frame (dicts with ``event``, ``object`` and more).
    ``feature_set`` and ``weights`` say which maps were fused, with which weight each.
    """

    box: torch.Tensor
    score: float
    phase: str
    feature_set: str = "static"
    weights: dict[str, float] = field(default_factory=dict)
    boxes: torch.Tensor | None = None
    scores: list[float] = field(default_factory=list)
    phases: list[str] = field(default_factory=list)
    events: list[dict] = field(default_factory=list)


@dataclass
class TrackResult:
    """A whole clip's track: object 0's ``boxes`` ``(T, 4)``, ``scores`` ``(T,)`` and ``phases``; every
    object's ``object_boxes`` ``(T, K, 4)``, ``object_scores`` ``(T, K)`` and ``object_phases`` (T lists of
    K); ``seconds``, the wall time of each frame (their sum is the run's: in :meth:`SalientTracker.run` the
    first frame of a batch also waits for the batch's maps); per frame the ``feature_sets`` and fusion ``weights``; the ``events`` (each
    with its 0-based ``frame``)."""

    boxes: torch.Tensor
    scores: torch.Tensor
    phases: list[str]
    seconds: list[float]
    feature_sets: list[str] = field(default_factory=list)
    weights: list[dict[str, float]] = field(default_factory=list)
    events: list[dict] = field(default_factory=list)
    object_boxes: torch.Tensor | None = None
    object_scores: torch.Tensor | None = None
    object_phases: list[list[str]] = field(default_factory=list)

    @property
    def num_objects(self) -> int:
        return 1 if self.object_boxes is None else self.object_boxes.shape[1]



def result_of_steps(steps: list[TrackStep], seconds: list[float]) -> TrackResult:
    """The :class:`TrackResult` of streamed steps (one per frame) and the seconds each took.

    A step that leaves ``boxes``, ``scores`` or ``phases`` unset is one object's: its ``box``, ``score`` and
    ``phase``.

    >>> steps = [TrackStep(torch.tensor([1.0, 2.0, 3.0, 4.0]), 0.5, "tracking") for _ in range(3)]
    >>> result = result_of_steps(steps, [0.1, 0.1, 0.1])
    >>> result.boxes.shape, result.object_boxes.shape, result.num_objects
    (torch.Size([3, 4]), torch.Size([3, 1, 4]), 1)
    """
    steps = [_with_objects(s) for s in steps]
    return TrackResult(
        boxes=torch.stack([s.box for s in steps]),
        scores=torch.tensor([s.score for s in steps]),
        phases=[s.phase for s in steps],
        seconds=seconds,
        feature_sets=[s.feature_set for s in steps],
        weights=[s.weights for s in steps],
        events=[event for s in steps for event in s.events],
        object_boxes=torch.stack([s.boxes for s in steps]),
        object_scores=torch.tensor([s.scores for s in steps]),
        object_phases=[s.phases for s in steps],
    )


def _with_objects(step: TrackStep) -> TrackStep:
    """``step`` with its per-object fields filled from object 0's where a one-object tracker left them unset."""
    if step.boxes is not None and step.scores and step.phases:
        return step
    return TrackStep(
        box=step.box, score=step.score, phase=step.phase, feature_set=step.feature_set, weights=step.weights,
        boxes=step.box.reshape(1, 4) if step.boxes is None else step.boxes,
        scores=step.scores or [step.score], phases=step.phases or [step.phase], events=step.events,
    )


class StartBoxRequired(SaltorchError):
    """Raised by ``init(frame, box=None)`` of a tracker that cannot find the object itself (it needs a box)."""


MIN_START_SIDE = 1.0
"""A start box's part inside the frame must be wider and higher than this, in original pixels: a box of 1 px
(or a sliver of one left inside the frame) holds no appearance to follow, and OpenCV's trackers and the
integral-image box sums degenerate on it."""


class BadStartBox(SaltorchError, ValueError):
    """A start box no tracker can start from: not finite, zero area, outside the frame, or at most
    :data:`MIN_START_SIDE` px a side inside it (see :func:`check_start_box`)."""


def check_start_box(box: torch.Tensor | Sequence[float], frame_size: tuple[int, int], where: str,
                    scale: tuple[float, float] = (1.0, 1.0)) -> None:
    """Refuse a start box no tracker can start from, with one line naming ``where`` it came from.

    The rule, in the original frames' pixels: the box ``(x, y, w, h)`` must be finite, have ``w > 0`` and
    ``h > 0``, overlap the frame, and its part inside the frame must be more than :data:`MIN_START_SIDE`
    (1) px wide and more than 1 px high. A box that only partly leaves the frame passes when what is left
    inside is larger than that.

    Args:
        box: ``(4,)`` ``(x, y, w, h)``, 0-based pixels of the frames of ``frame_size``.
        frame_size: ``(H, W)`` of those frames.
        where: what the box came from, named first in the message (``"gt.txt line 1"``, ``"--init-box"``).
        scale: ``(sx, sy)``, those frames' pixels per original pixel (:attr:`Clip.scale
            <saltorch.data.base.Clip.scale>`); ``(1, 1)`` when ``box`` is in the original frames' pixels.

    Raises:
        BadStartBox: ``<where>: the start box x,y,w,h = ... (1-based original pixels) ...`` saying which rule
            it breaks.

    >>> check_start_box([10.0, 10.0, 20.0, 30.0], (48, 64), "--init-box")  # fine: returns None
    >>> check_start_box([10.0, 10.0, 1.0, 30.0], (48, 64), "gt.txt line 1")
    Traceback (most recent call last):
    ...
    saltorch.tracking.protocol.BadStartBox: gt.txt line 1: the start box x,y,w,h = 11,11,1,30 (1-based original pixels) is 1x30 px inside the 64x48 frame; a start box needs more than 1 px a side
    """
    values = [float(v) for v in (box.detach().cpu().double().reshape(-1).tolist()
                                 if isinstance(box, torch.Tensor) else box)]
    if len(values) != 4:
        raise BadStartBox(f"{where}: a start box is 4 numbers x,y,w,h, got {len(values)}")
    sx, sy = scale
    x, y, w, h = values[0] / sx, values[1] / sy, values[2] / sx, values[3] / sy  # original pixels
    height, width = round(frame_size[0] / sy), round(frame_size[1] / sx)
    text = f"{where}: the start box x,y,w,h = {x + 1:g},{y + 1:g},{w:g},{h:g} (1-based original pixels)"
    if not all(math.isfinite(v) for v in (x, y, w, h)):
        raise BadStartBox(f"{text} is not finite (a NaN box marks the target absent: nothing to start from)")
    if w <= 0 or h <= 0:
        raise BadStartBox(f"{text} has zero area (w and h must be > 0)")
    inside_w, inside_h = min(x + w, width) - max(x, 0.0), min(y + h, height) - max(y, 0.0)
    if inside_w <= 0 or inside_h <= 0:
        raise BadStartBox(f"{text} lies outside the {width}x{height} frame")
    if inside_w <= MIN_START_SIDE or inside_h <= MIN_START_SIDE:
        raise BadStartBox(f"{text} is {inside_w:g}x{inside_h:g} px inside the {width}x{height} frame; a start box "
                          f"needs more than {MIN_START_SIDE:g} px a side")


def check_clip_start_box(clip, box: torch.Tensor | None = None) -> None:
    """:func:`check_start_box` for a start box on ``clip``'s first frame.

    Args:
        clip: a :class:`~saltorch.data.base.Clip`.
        box: ``(4,)`` in the clip's working pixels; None, or a box equal to its first ground-truth box, checks
            that box as read from the file (original pixels, no float32 round trip), named by its file and line.
            A clip without a first box (None) passes: nothing to check.

    Raises:
        BadStartBox: see :func:`check_start_box`.
    """
    truth = clip.groundtruth
    from_file = truth is not None and len(truth) and not torch.isnan(truth[0]).any() and (
        box is None or torch.equal(torch.as_tensor(box, dtype=truth.dtype).reshape(-1), truth[0]))
    if from_file:
        check_start_box(clip.native_groundtruth[0], clip.native_size, clip.groundtruth_line(0))
    elif box is not None:
        check_start_box(clip.to_native(torch.as_tensor(box).reshape(-1)), clip.native_size,
                        f"the start box given for {clip.name}")


@runtime_checkable
class Tracker(Protocol):
    """What the evaluation, the sweeps and the experiments know of a tracker.

    ``init(frame, box=None)`` starts on ``frame`` ``(3, H, W)`` from ``box`` ``(4,)`` (None: the tracker finds
    the object itself, or raises :class:`StartBoxRequired`); ``step(frame)`` tracks one more frame; both
    return a :class:`TrackStep`. ``run(clip, init_box=None, progress=None)`` tracks a whole clip (a
    :class:`~saltorch.data.base.Clip`) and returns a :class:`TrackResult`; ``progress`` is called with the
    number of frames done after each. A class without ``run`` of its own gets :func:`track_clip`'s.
    """

    def init(self, frame: torch.Tensor, box: torch.Tensor | None = None) -> TrackStep: ...

    def step(self, frame: torch.Tensor) -> TrackStep: ...

    def run(self, clip, init_box: torch.Tensor | None = None,
            progress: Callable[[int], None] | None = None) -> TrackResult: ...


def track_frames(tracker, frames: Iterable[torch.Tensor], init_box: torch.Tensor | None = None,
                 progress: Callable[[int], None] | None = None) -> TrackResult:
    """Drive ``tracker`` (anything with ``init`` and ``step``) over ``frames``, each ``(3, H, W)``: ``init`` on
    the first from ``init_box`` ``(4,)``, ``step`` on the others.

    ``seconds`` holds the time of each ``init`` or ``step`` call (reading the frames is not counted), and
    ``progress`` is called with the number of frames done after each.

    Raises:
        TypeError: ``init`` or ``step`` returned something other than a :class:`TrackStep`.
        SaltorchError: ``frames`` is empty.
    """
    steps, seconds = [], []
    for frame in frames:
        started = time.perf_counter()
        step = tracker.init(frame, init_box) if not steps else tracker.step(frame)
        seconds.append(time.perf_counter() - started)
        if not isinstance(step, TrackStep):
            method = "init" if not steps else "step"
            raise TypeError(f"{type(tracker).__name__}.{method} returned {type(step).__name__}, expected a TrackStep")
        steps.append(step)
        if progress is not None:
            progress(len(steps))
    if not steps:
        raise SaltorchError(f"{type(tracker).__name__}: no frame to track")
    return result_of_steps(steps, seconds)


def track_clip(tracker, clip, init_box: torch.Tensor | None = None,
               progress: Callable[[int], None] | None = None) -> TrackResult:
    """The whole-clip loop of :class:`Tracker`: :func:`track_frames` over ``clip.frames()``.

    >>> from saltorch.data import SyntheticClip
    >>> class HoldFirstBox:  # a tracker that never moves
    ...     def init(self, frame, box=None):
    ...         self.box = torch.as_tensor(box, dtype=torch.float32)
    ...         return TrackStep(self.box, 1.0, "tracking")
    ...     def step(self, frame):
    ...         return TrackStep(self.box, 1.0, "tracking")
    >>> clip = SyntheticClip("moving_object", seed=0, frames=4)
    >>> track_clip(HoldFirstBox(), clip, clip.groundtruth[0]).boxes.shape
    torch.Size([4, 4])

    Raises:
        BadStartBox: ``init_box`` is one no tracker can start from (:func:`check_clip_start_box`).
    """
    if init_box is not None:
        check_clip_start_box(clip, init_box)
    return track_frames(tracker, clip.frames(), init_box, progress)


class StepLoop:
    """A mixin that gives a class with ``init`` and ``step`` the protocol's ``run`` (:func:`track_clip`)."""

    def run(self, clip, init_box: torch.Tensor | None = None,
            progress: Callable[[int], None] | None = None) -> TrackResult:
        return track_clip(self, clip, init_box, progress)
