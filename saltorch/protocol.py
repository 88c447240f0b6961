"""The tracker protocol: what every tracker saltorch runs (its own, the comparison trackers, a user's) says.

A tracker has ``init(frame, box=None) -> TrackStep``, ``step(frame) -> TrackStep`` and
``run(clip, init_box=None, progress=None) -> TrackResult``; frames are ``(3, H, W)`` RGB in [0, 1], boxes
``(x, y, w, h)`` 0-based pixels of the frames it is given (the clip's working size). :class:`Tracker` says it
as a :class:`typing.Protocol`; :func:`track_clip` is the one whole-clip loop, for any tracker with ``init`` and
``step`` (a tracker's ``run`` may be it, as the comparison trackers' is, or a faster one of its own, as
:class:`~saltorch.tracker.SalientTracker`'s batched run).

A tracker that cannot find the object itself raises :class:`StartBoxRequired` from ``init(frame, None)``.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from typing import Protocol, runtime_checkable

import torch

from saltorch.errors import SaltorchError

__all__ = [
    "StartBoxRequired", "StepLoop", "TrackResult", "TrackStep", "Tracker", "result_of_steps", "track_clip",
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
    """
    return track_frames(tracker, clip.frames(), init_box, progress)


class StepLoop:
    """A mixin that gives a class with ``init`` and ``step`` the protocol's ``run`` (:func:`track_clip`)."""

    def run(self, clip, init_box: torch.Tensor | None = None,
            progress: Callable[[int], None] | None = None) -> TrackResult:
        return track_clip(self, clip, init_box, progress)
