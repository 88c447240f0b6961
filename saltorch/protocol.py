"""The tracker protocol: what every tracker saltorch runs (its own, the comparison trackers, a user's) says.

A tracker has ``init(frame, box=None) -> TrackStep``, ``step(frame) -> TrackStep`` and
``run(clip, init_box=None, progress=None) -> TrackResult``; frames are ``(3, H, W)`` RGB in [0, 1], boxes
``(x, y, w, h)`` 0-based pixels of the frames it is given (the clip's working size).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import torch

__all__ = ["TrackResult", "TrackStep", "result_of_steps"]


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
    """The :class:`TrackResult` of streamed steps (one per frame) and the seconds each took."""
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
