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
from saltorch.fusion import (
    BOTH,
    FEATURE_SETS,
    MOTION,
    STATIC,
    MotionFeatureSettings,
    MotionSaliency,
    StaticSaliency,
    adaptive_fuse,
    frame_difference_motion,
    fuse_maps,
    select_features,
)
from saltorch.likelihood import BoxScorer, object_description

ESTABLISHING, FOLLOWING, SEARCHING = "establishing", "following", "searching"


class FrameSaliency(NamedTuple):
    """The feature maps of a batch of frames, before fusion.

    ``static`` ``(B, Ks, H, W)`` and ``motion`` ``(B, Km, H, W)`` hold the maps of the sets each frame uses
    (zeros for a set a frame does not use); ``selection`` ``(B,)`` the set codes of
    :func:`~saltorch.fusion.select_features` (``STATIC`` for a frame with no previous frame).
    """

    static: torch.Tensor
    motion: torch.Tensor
    selection: torch.Tensor

    def frame(self, index: int) -> FrameSaliency:
        return FrameSaliency(*(part[index : index + 1] for part in self))


@dataclass
class TrackStep:
    """What the tracker says of one frame: ``box`` ``(4,)`` (NaN when it has none), its eq. 12 ``score``,
    the ``phase``, the ``feature_set`` used and the fusion ``weights`` of each map."""

    box: torch.Tensor
    score: float
    phase: str
    feature_set: str = "static"
    weights: dict[str, float] = field(default_factory=dict)


@dataclass
class TrackResult:
    """A whole clip's track: ``boxes`` ``(T, 4)``, ``scores`` ``(T,)``, ``phases``, ``seconds`` per frame, and
    per frame the ``feature_sets`` and fusion ``weights``."""

    boxes: torch.Tensor
    scores: torch.Tensor
    phases: list[str]
    seconds: list[float]
    feature_sets: list[str] = field(default_factory=list)
    weights: list[dict[str, float]] = field(default_factory=list)
    events: list[dict] = field(default_factory=list)


def motion_settings(config: Config) -> MotionFeatureSettings:
    """The flat settings record of :class:`~saltorch.fusion.MotionSaliency` from the ``flow`` and
    ``features.motion`` sections."""
    flow, motion = config.flow, config.features.motion
    return MotionFeatureSettings(
        points=flow.points,
        backend=flow.backend,
        max_points=flow.max_points,
        spacing=flow.spacing,
        margin=flow.margin,
        win_size=flow.win_size,
        lk_levels=flow.levels,
        sigma=flow.sigma,
        min_weight=flow.min_weight,
        min_relative_motion=motion.min_relative_motion,
        contrast_levels=motion.contrast.levels,
        contrast_window=motion.contrast.window,
        contrast_working_side=motion.contrast.working_side,
        histogram_range=motion.center_surround.range,
        histogram_bins=motion.center_surround.bins,
        histogram_mode=motion.center_surround.mode,
        histogram_working_side=motion.center_surround.working_side,
        histogram_stride=motion.center_surround.stride,
        gmm_components=motion.distribution.components,
        gmm_iterations=motion.distribution.iterations,
        gmm_working_side=motion.distribution.working_side,
    )


class SalientTracker:
    """Tracks the salient object of a frame sequence (one object, one filter).

    Every frame: the frame difference picks the static or the motion feature set (``fusion.selection``), the
    selected maps are fused with saliency-ratio weights from the previous box (``fusion.weighting``), and the
    particle filter scores its particles on the fused map. Frame 1 starts from the given box or the CRF
    detection on the static maps with the fixed weights.

    Args:
        config: the resolved :class:`~saltorch.config.Config`; the tracker reads ``seed``, ``device``,
            ``features``, ``flow``, ``fusion``, ``detection`` and ``tracker``.
    """

    def __init__(self, config: Config) -> None:
        self.config = config
        self.device = _resolve_device(config.device)
        fusion = config.fusion
        self.static = StaticSaliency(config.features, fusion.features, fusion.weights).to(self.device)
        self.motion = MotionSaliency(motion_settings(config), fusion.motion_features).to(self.device)
        self.filter: ParticleFilter | None = None
        self._frame_size: tuple[int, int] | None = None
        self._generator: torch.Generator | None = None
        self._previous_frame: torch.Tensor | None = None
        self._previous_box: torch.Tensor | None = None
        self._previous_histogram: torch.Tensor | None = None

    # -- the maps of every frame -------------------------------------------------------------------------
    def analyse(self, frames: torch.Tensor, previous: torch.Tensor | None = None) -> FrameSaliency:
        """The selected feature maps of frames ``(B, 3, H, W)``; ``previous`` ``(3, H, W)`` is the frame before
        ``frames[0]`` (``None``: the first frame has no motion and uses the static set)."""
        settings = self.config.fusion
        frames = frames.to(self.device)
        batch, _, height, width = frames.shape
        selection = torch.full((batch,), STATIC, dtype=torch.long, device=self.device)
        if previous is not None:
            pairs = torch.cat([previous.to(self.device)[None], frames[:-1]])
        else:
            pairs = frames[:-1]
        paired = slice(1, batch) if previous is None else slice(0, batch)
        with torch.no_grad():
            if len(pairs):
                border, whole = frame_difference_motion(pairs, frames[paired], settings.band, settings.smoothing)
                selection[paired] = select_features(
                    border, whole, settings.border_threshold, settings.whole_threshold, settings.selection
                )
            static = torch.zeros(batch, len(self.static.names), height, width, device=self.device)
            wants_static = (selection == STATIC) | (selection == BOTH)
            if wants_static.any():
                static[wants_static] = self.static.feature_maps(frames[wants_static])
            motion = torch.zeros(batch, len(self.motion.names), height, width, device=self.device)
            wants_motion = (selection == MOTION) | (selection == BOTH)
            if wants_motion.any():
                offset = 1 if previous is None else 0  # frames[i] pairs with pairs[i - offset]
                index = wants_motion.nonzero().flatten()
                motion[index] = self.motion(pairs[index - offset], frames[index])[0]
        return FrameSaliency(static, motion, selection)

    def fuse(self, analysis: FrameSaliency, previous_box: torch.Tensor | None) -> tuple[torch.Tensor, str, dict[str, float]]:
        """The fused map ``(1, 1, H, W)`` of one frame's analysis, its feature set and the weight of each map."""
        settings = self.config.fusion
        code = int(analysis.selection[0])
        parts = []
        if code in (STATIC, BOTH):
            parts.append((analysis.static, self.static.names, settings.weights))
        if code in (MOTION, BOTH):
            parts.append((analysis.motion, self.motion.names, settings.motion_weights))
        maps = torch.cat([p[0] for p in parts], dim=1)
        names = [name for p in parts for name in p[1]]
        fixed = torch.tensor([w for p in parts for w in p[2]], dtype=maps.dtype, device=maps.device)
        if settings.weighting == "saliency_ratio" and previous_box is not None:
            fused, weights = adaptive_fuse(maps, previous_box.view(1, 4).to(maps), settings.enlarge, fixed)
        else:
            weights = (fixed / fixed.sum()).view(1, -1)
            fused = fuse_maps(maps, fixed)
        return fused, FEATURE_SETS[code], dict(zip(names, weights[0].tolist()))

    def saliency_maps(self, frames: torch.Tensor, previous: torch.Tensor | None = None) -> torch.Tensor:
        """The fused maps ``(B, 1, H, W)`` of frames with fixed weights (no previous box)."""
        analysis = self.analyse(frames, previous)
        return torch.cat([self.fuse(analysis.frame(i), None)[0] for i in range(len(frames))])

    def detect(self, frame: torch.Tensor, analysis: FrameSaliency) -> torch.Tensor:
        """Attention establishing on one frame ``(1, 3, H, W)``: the detected box ``(4,)``, NaN if none. The CRF
        runs on the static maps (computed here when the frame selected the motion set)."""
        settings = self.config.detection
        static = analysis.static
        if int(analysis.selection[0]) == MOTION:
            with torch.no_grad():
                static = self.static.feature_maps(frame.to(self.device))
        if settings.method == "threshold":
            fused = fuse_maps(static, torch.tensor(self.config.fusion.weights))
            return detect_salient_box(fused, settings.threshold, settings.box_fraction)[0]
        _, boxes = detect_salient_object(
            static,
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

    def _scorer(self, fused: torch.Tensor, frame: torch.Tensor) -> BoxScorer:
        """The particle score of one frame (eqs. 3, 12-16) against the last estimate and its histogram."""
        settings = self.config.likelihood
        return BoxScorer(
            fused,
            frame.to(self.device),
            a=settings.object_gain,
            b=settings.spatial_gain,
            beta1=settings.displacement_gain,
            beta2=settings.histogram_gain,
            form=settings.form,
            band=settings.band,
            band_unit=settings.band_unit,
            edge_method=settings.edges,
            histogram_bins=settings.histogram_bins,
            histogram_stride=settings.histogram_stride,
            previous_box=None if self._previous_box is None else self._previous_box.view(1, 4),
            previous_histogram=self._previous_histogram,
        )

    def _remember(self, frame: torch.Tensor, box: torch.Tensor, scorer: BoxScorer) -> None:
        """Keep what the next frame's temporal coherence compares with: the box and its colour histogram."""
        self._previous_frame, self._previous_box = frame[0], box
        if self.config.likelihood.histogram_gain > 0:
            self._previous_histogram = scorer.histograms(box.view(1, 1, 4).double())[:, 0]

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
        self._previous_frame = frame[0]
        if torch.isnan(box).any():
            self._previous_box = None
            return TrackStep(box.cpu(), math.nan, SEARCHING, FEATURE_SETS[int(analysis.selection[0])])
        fused, feature_set, weights = self.fuse(analysis, None)
        self._start_filter(box)
        self._previous_histogram = None
        scorer = self._scorer(fused, frame)
        self._remember(frame, box, scorer)
        score = object_description(scorer.object_integral, box.view(1, 1, 4)).item()
        return TrackStep(box.cpu(), score, ESTABLISHING, feature_set, weights)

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
        """Track one more frame ``(3, H, W)``; ``analysis`` passes its maps when already computed (they must
        have been computed with the previous frame as ``previous``)."""
        if self._frame_size is None:
            raise RuntimeError("SalientTracker.step called before init")
        frame = _as_batch(frame)
        if tuple(frame.shape[-2:]) != self._frame_size:
            raise ValueError(f"frame: expected size {self._frame_size}, got {tuple(frame.shape[-2:])}")
        if analysis is None:
            analysis = self.analyse(frame, self._previous_frame)
        if self.filter is None:  # still searching: try the detection again
            return self.init(frame, analysis=analysis)
        fused, feature_set, weights = self.fuse(analysis, self._previous_box)
        scorer = self._scorer(fused, frame)
        box = self.filter.step(scorer)
        value = object_description(scorer.object_integral, box.view(1, 1, 4)).item()
        self._remember(frame, box[0], scorer)
        return TrackStep(box[0].cpu(), value, FOLLOWING, feature_set, weights)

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
        previous = None
        for frames in _batches(clip, self.config.tracker.batch_frames):
            started = time.perf_counter()
            batch = self.analyse(frames, previous)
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
            previous = frames[-1]
        return TrackResult(
            boxes=torch.stack([s.box for s in steps]),
            scores=torch.tensor([s.score for s in steps]),
            phases=[s.phase for s in steps],
            seconds=seconds,
            feature_sets=[s.feature_set for s in steps],
            weights=[s.weights for s in steps],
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
