"""The salient-object tracker: saliency maps -> particle scores -> particle filter -> box.

Two ways to drive it, giving the same track for the same seed:

* streaming, for live video: ``tracker.init(frame, box=None)`` then ``tracker.step(frame)`` per frame;
* batched, for a whole clip: ``tracker.run(clip)``, which computes the saliency maps ``batch_frames``
  frames at a time (the feature operators are batched over frames) and filters frame by frame.

Phases (PAPER.md, "Idea"): ``establishing`` (frame 1: the given box or the detection), ``following`` (the
filter), ``searching`` (no box yet: detection found nothing salient, it is retried on the next frame).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from typing import NamedTuple

import torch

from saltorch.config import Config
from saltorch.detection import detect_salient_box, detect_salient_object
from saltorch.errors import ConfigError
from saltorch.filter import ESTIMATORS, RESAMPLERS, ParticleFilter
from saltorch.fusion import StaticSaliency
from saltorch.likelihood import integral_image, object_description

ESTABLISHING, FOLLOWING, SEARCHING = "establishing", "following", "searching"


class FrameSaliency(NamedTuple):
    """The saliency of a batch of frames: feature ``maps`` ``(B, K, H, W)`` and the ``fused`` map
    ``(B, 1, H, W)``."""

    maps: torch.Tensor
    fused: torch.Tensor

    def frame(self, index: int) -> FrameSaliency:
        return FrameSaliency(self.maps[index : index + 1], self.fused[index : index + 1])


@dataclass
class TrackStep:
    """What the tracker says of one frame: ``box`` ``(4,)`` (NaN when it has none), its eq. 12 ``score``,
    the ``phase``."""

    box: torch.Tensor
    score: float
    phase: str


@dataclass
class TrackResult:
    """A whole clip's track: ``boxes`` ``(T, 4)``, ``scores`` ``(T,)``, ``phases``, ``seconds`` per frame."""

    boxes: torch.Tensor
    scores: torch.Tensor
    phases: list[str]
    seconds: list[float]
    events: list[dict] = field(default_factory=list)


class SalientTracker:
    """Tracks the salient object of a frame sequence (one object, one filter).

    Args:
        config: the resolved :class:`~saltorch.config.Config`; the tracker reads ``seed``, ``device``,
            ``features``, ``fusion``, ``detection`` and ``tracker``.
    """

    def __init__(self, config: Config) -> None:
        self.config = config
        self.device = _resolve_device(config.device)
        self.saliency = StaticSaliency(config.features, config.fusion.features, config.fusion.weights).to(self.device)
        self.filter: ParticleFilter | None = None
        self._frame_size: tuple[int, int] | None = None
        self._generator: torch.Generator | None = None

    # -- the two pieces every frame goes through ---------------------------------------------------------
    def analyse(self, frames: torch.Tensor) -> FrameSaliency:
        """The feature maps ``(B, K, H, W)`` and the fused map ``(B, 1, H, W)`` of frames ``(B, 3, H, W)``."""
        with torch.no_grad():
            return FrameSaliency(*self.saliency(frames.to(self.device)))

    def saliency_maps(self, frames: torch.Tensor) -> torch.Tensor:
        """The fused saliency map ``(B, 1, H, W)`` of frames ``(B, 3, H, W)`` in [0, 1]."""
        return self.analyse(frames).fused

    def detect(self, frame: torch.Tensor, analysis: FrameSaliency) -> torch.Tensor:
        """Attention establishing on one frame ``(1, 3, H, W)``: the detected box ``(4,)``, NaN if none."""
        settings = self.config.detection
        if settings.method == "threshold":
            return detect_salient_box(analysis.fused, settings.threshold, settings.box_fraction)[0]
        _, boxes = detect_salient_object(
            analysis.maps,
            frame.to(self.device),
            self.config.fusion.weights,
            solver=settings.solver,
            pairwise_weight=settings.pairwise_weight,
            box_fraction=settings.box_fraction,
            iterations=settings.iterations,
            temperature=settings.temperature,
            unit_peak=settings.unit_peak,
        )
        return boxes[0]

    def _score_function(self, saliency: torch.Tensor) -> Callable[[torch.Tensor], torch.Tensor]:
        squared_integral = integral_image(saliency * saliency)
        gain = self.config.tracker.object_gain
        return lambda particles: gain * object_description(squared_integral, particles)

    # -- streaming API -----------------------------------------------------------------------------------
    def init(
        self, frame: torch.Tensor, box: torch.Tensor | None = None, analysis: FrameSaliency | None = None
    ) -> TrackStep:
        """Start on ``frame`` ``(3, H, W)``: from ``box`` ``(4,)`` when given (``init: groundtruth``), else from
        the detection (:meth:`detect`). ``analysis`` passes the frame's maps when already computed. Resets the
        random generator to the config's seed."""
        frame = _as_batch(frame)
        self._frame_size = tuple(frame.shape[-2:])
        self._generator = torch.Generator(device=self.device).manual_seed(self.config.seed)
        self.filter = None
        if analysis is None:
            analysis = self.analyse(frame)
        if box is None:
            box = self.detect(frame, analysis)
        box = torch.as_tensor(box, dtype=torch.float32, device=self.device).reshape(4)
        if torch.isnan(box).any():
            return TrackStep(box.cpu(), math.nan, SEARCHING)
        self._start_filter(box)
        score = object_description(integral_image(analysis.fused**2), box.view(1, 1, 4)).item()
        return TrackStep(box.cpu(), score, ESTABLISHING)

    def _start_filter(self, box: torch.Tensor) -> None:
        settings = self.config.tracker
        self.filter = ParticleFilter(
            box.view(1, 4),
            settings.particles,
            torch.tensor(settings.motion_noise),
            self._frame_size,
            settings.min_size,
            resampler=RESAMPLERS[settings.resample],
            estimator=ESTIMATORS[settings.estimate],
            ess_fraction=settings.ess_fraction,
            generator=self._generator,
        )

    def step(self, frame: torch.Tensor, analysis: FrameSaliency | None = None) -> TrackStep:
        """Track one more frame ``(3, H, W)``; ``analysis`` passes its maps when already computed."""
        if self._frame_size is None:
            raise RuntimeError("SalientTracker.step called before init")
        frame = _as_batch(frame)
        if tuple(frame.shape[-2:]) != self._frame_size:
            raise ValueError(f"frame: expected size {self._frame_size}, got {tuple(frame.shape[-2:])}")
        if analysis is None:
            analysis = self.analyse(frame)
        if self.filter is None:  # still searching: try the detection again
            return self.init(frame, analysis=analysis)
        score = self._score_function(analysis.fused)
        box = self.filter.step(score)
        value = object_description(integral_image(analysis.fused**2), box.view(1, 1, 4)).item()
        return TrackStep(box[0].cpu(), value, FOLLOWING)

    # -- batched API -------------------------------------------------------------------------------------
    def initial_box(self, clip) -> torch.Tensor | None:
        """The box the track starts from: frame 1's ground truth with ``tracker.init: groundtruth``, ``None``
        (detect it) with ``saliency``. Raises ConfigError when the clip has no box on frame 1 to start from."""
        if self.config.tracker.init != "groundtruth":
            return None
        if clip.groundtruth is None or torch.isnan(clip.groundtruth[0]).any():
            raise ConfigError(
                f"tracker.init: got 'groundtruth', but {clip.name} has no ground-truth box on frame 1; "
                "allowed here: 'saliency'"
            )
        return clip.groundtruth[0]

    def run(self, clip, init_box: torch.Tensor | None = None, progress: Callable[[int], None] | None = None) -> TrackResult:
        """Track a whole clip (any :class:`~saltorch.data.base.Clip`).

        Args:
            clip: the frames; with ``tracker.init: groundtruth`` its first ground-truth box starts the track.
            init_box: ``(4,)`` overrides the start box.
            progress: called with the number of frames done after each frame (a progress bar's update).

        Returns:
            :class:`TrackResult` with one row per frame.
        """
        if init_box is None:
            init_box = self.initial_box(clip)
        steps, seconds = [], []
        for frames in _batches(clip, self.config.tracker.batch_frames):
            started = time.perf_counter()
            batch = self.analyse(frames)
            per_frame_features = (time.perf_counter() - started) / len(frames)
            for index, frame in enumerate(frames):
                started = time.perf_counter()
                analysis = batch.frame(index)
                if not steps:
                    result = self.init(frame, init_box, analysis=analysis)
                else:
                    result = self.step(frame, analysis=analysis)
                steps.append(result)
                seconds.append(per_frame_features + time.perf_counter() - started)
                if progress is not None:
                    progress(len(steps))
        return TrackResult(
            boxes=torch.stack([s.box for s in steps]),
            scores=torch.tensor([s.score for s in steps]),
            phases=[s.phase for s in steps],
            seconds=seconds,
        )


def _resolve_device(name: str) -> torch.device:
    try:
        device = torch.device(name)
    except RuntimeError:
        raise ConfigError(f"device: got {name!r}, allowed: 'cpu', 'cuda' or 'cuda:N'") from None
    if device.type == "cuda" and not torch.cuda.is_available():
        raise ConfigError(f"device: got {name!r}, but CUDA is not available here; allowed: 'cpu'")
    return device


def _as_batch(frame: torch.Tensor) -> torch.Tensor:
    if frame.dim() == 3:
        frame = frame.unsqueeze(0)
    if frame.dim() != 4 or frame.shape[:2] != (1, 3):
        raise ValueError(f"frame: expected (3, H, W) or (1, 3, H, W), got {tuple(frame.shape)}")
    return frame


def _batches(clip, batch_size: int) -> Iterator[torch.Tensor]:
    yield from clip.batches(batch_size)
