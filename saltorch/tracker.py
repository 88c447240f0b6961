"""The salient-object tracker: saliency maps -> particle scores -> particle filter -> box -> attention check.

Two ways to drive it, giving the same track for the same seed:

* streaming, for live video: ``tracker.init(frame, box=None)`` then ``tracker.step(frame)`` per frame;
* batched, for a whole clip: ``tracker.run(clip)``, which computes the saliency maps ``batch_frames``
  frames at a time (the feature operators are batched over frames) and filters frame by frame.

Attention (PAPER.md, "Idea" and section 7) goes through four phases, recorded for every frame:
``establishing`` (a track starts: the given box or the CRF detection), ``following`` (the filter),
``shifting`` (the held object was lost and attention moved to another: a re-detection, or the filter's
particles spread over the frame), ``searching`` (nothing is held: the detection found nothing salient, and
is retried on the next frame). The events ``established``, ``lost`` (with the reason) and ``shifted`` (or
``reacquired`` when the new box is the old object again) go into the results.

``tracker.objects: K`` tracks K objects at once, one filter each; every object's saliency map has the boxes
the other objects hold zeroed (grown by ``attention.suppress_enlarge``), so two filters do not share an
object. Object 0 is the primary track (``TrackStep.box``, ``TrackResult.boxes``).
"""

from __future__ import annotations

import logging
import math
import time
from collections import deque
from collections.abc import Callable, Iterator
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from typing import NamedTuple

import torch

from saltorch.config import Config
from saltorch.detection import detect_salient_box, detect_salient_object
from saltorch.errors import ConfigError
from saltorch.attention import attention_check, fraction_inside, pop_out, suppress_boxes
from saltorch.filter import ESTIMATORS, RESAMPLERS, ParticleFilter, clamp_boxes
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
from saltorch.likelihood import BoxScorer, RegionScorer, edge_map
from saltorch.metrics import iou
from saltorch.protocol import TrackResult, TrackStep, result_of_steps

ESTABLISHING, FOLLOWING, SHIFTING, SEARCHING = "establishing", "following", "shifting", "searching"
SCENE_CUT = "scene_cut"
CUT_HISTORY = 15  # frames whose differences set the level a cut stands out from
PHASES = (ESTABLISHING, FOLLOWING, SHIFTING, SEARCHING)

log = logging.getLogger(__name__)


class FrameSaliency(NamedTuple):
    """The feature maps of a batch of frames, before fusion.

    ``static`` ``(B, Ks, H, W)`` and ``motion`` ``(B, Km, H, W)`` hold the maps of the sets each frame uses
    (zeros for a set a frame does not use); ``selection`` ``(B,)`` the set codes of
    :func:`~saltorch.fusion.select_features` (``STATIC`` for a frame with no previous frame); ``change``
    ``(B,)`` the whole-frame mean difference from the previous frame (NaN without one).
    """

    static: torch.Tensor
    motion: torch.Tensor
    selection: torch.Tensor
    change: torch.Tensor | None = None

    def frame(self, index: int) -> FrameSaliency:
        return FrameSaliency(*(None if part is None else part[index : index + 1] for part in self))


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


@dataclass
class _Attention:
    """One object's attention: its filter and what the next frame compares with."""

    id: int
    filter: ParticleFilter | None = None
    box: torch.Tensor | None = None  # (4,) the last estimate, on the device
    histogram: torch.Tensor | None = None  # (1, K) its colour histogram, for eq. 14
    level: float = math.nan  # running level of F(estimate)
    low_frames: int = 0
    held: bool = False  # has held an object before: a new one is a shift
    lost_box: torch.Tensor | None = None  # the box held when it was lost
    report: torch.Tensor | None = None  # the box reported while searching (the last one held)
    settling: int = 0  # frames left after a shift in which the detection may still refine the box


class SalientTracker:
    """Tracks the salient object(s) of a frame sequence: K objects (``tracker.objects``), one filter each.

    Every frame: the frame difference picks the static or the motion feature set (``fusion.selection``), the
    selected maps are fused with saliency-ratio weights from object 0's previous box (``fusion.weighting``),
    every object's particle filter scores its particles on the fused map with the other objects' boxes
    suppressed, and the attention check (:func:`attention_check`) decides whether each object is still
    there; a lost object shifts (``attention.shift``). A track starts from the given box or the CRF detection
    on the static maps with the fixed weights.

    Args:
        config: the resolved :class:`~saltorch.config.Config`; the tracker reads ``seed``, ``device``,
            ``features``, ``flow``, ``fusion``, ``detection``, ``likelihood``, ``tracker`` and ``attention``.
    """

    def __init__(self, config: Config) -> None:
        self.config = config
        self.device = _resolve_device(config.device)
        fusion = config.fusion
        # fusion.learned adds a learned map (and its weight) after the hand-made ones
        self.static = StaticSaliency.from_config(config).to(self.device)
        self.motion = MotionSaliency(motion_settings(config), fusion.motion_features).to(self.device)
        self.objects: list[_Attention] = []
        self._frame_size: tuple[int, int] | None = None
        self._generator: torch.Generator | None = None
        self._previous_frame: torch.Tensor | None = None
        self._frame_index = 0
        self._changes: deque[float] = deque(maxlen=CUT_HISTORY)
        self._edges: tuple[int, torch.Tensor] | None = None  # (frame index, its edge map)

    @property
    def filter(self) -> ParticleFilter | None:
        """Object 0's particle filter (``None`` while it searches)."""
        return self.objects[0].filter if self.objects else None

    # -- the maps of every frame -------------------------------------------------------------------------
    def analyse(self, frames: torch.Tensor, previous: torch.Tensor | None = None) -> FrameSaliency:
        """The selected feature maps of frames ``(B, 3, H, W)``; ``previous`` ``(3, H, W)`` is the frame before
        ``frames[0]`` (``None``: the first frame has no motion and uses the static set)."""
        settings = self.config.fusion
        frames = frames.to(self.device)
        batch, _, height, width = frames.shape
        selection = torch.full((batch,), STATIC, dtype=torch.long, device=self.device)
        change = torch.full((batch,), math.nan, device=self.device)
        if previous is not None:
            pairs = torch.cat([previous.to(self.device)[None], frames[:-1]])
        else:
            pairs = frames[:-1]
        paired = slice(1, batch) if previous is None else slice(0, batch)
        with torch.no_grad():
            if len(pairs):
                border, whole = frame_difference_motion(pairs, frames[paired], settings.band, settings.smoothing)
                change[paired] = whole.to(change)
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
        return FrameSaliency(static, motion, selection, change)

    def fuse(self, analysis: FrameSaliency, previous_box: torch.Tensor | None) -> tuple[torch.Tensor, str, dict[str, float]]:
        """The fused map ``(1, 1, H, W)`` of one frame's analysis, its feature set and the weight of each map."""
        settings = self.config.fusion
        code = int(analysis.selection[0])
        parts = []
        if code in (STATIC, BOTH):
            parts.append((analysis.static, self.static.names, self.static.weights.tolist()))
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

    def detect(self, frame: torch.Tensor, analysis: FrameSaliency, suppress: torch.Tensor | None = None) -> torch.Tensor:
        """Attention establishing on one frame ``(1, 3, H, W)``: the detected box ``(4,)``, NaN if nothing is
        salient. The CRF runs on the static maps (computed here when the frame selected the motion set), with
        the boxes ``suppress`` ``(M, 4)`` (held by other objects) zeroed."""
        settings = self.config.detection
        static = analysis.static
        frame = frame.to(self.device)
        if int(analysis.selection[0]) == MOTION:
            with torch.no_grad():
                static = self.static.feature_maps(frame)
        if suppress is not None:
            static = suppress_boxes(static, suppress, self.config.attention.suppress_enlarge)
        if settings.method == "threshold":
            fused = fuse_maps(static, self.static.weights)
            return detect_salient_box(fused, settings.threshold, settings.box_fraction)[0]
        _, boxes = detect_salient_object(
            static,
            frame,
            self.static.weights,
            solver=settings.solver,
            pairwise_weight=settings.pairwise_weight,
            box_fraction=settings.box_fraction,
            iterations=settings.iterations,
            temperature=settings.temperature,
            unit_peak=settings.unit_peak,
            single_component=self.config.tracker.objects > 1,
        )
        return boxes[0]

    def _scorer(self, fused: torch.Tensor, frame: torch.Tensor, target: _Attention, coherent: bool = True) -> RegionScorer:
        """The particle score of one frame (eqs. 3, 12-16) against the object's last estimate and histogram
        (``coherent=False``: no temporal coherence, for particles spread over the frame)."""
        settings = self.config.likelihood
        previous_box = target.box if coherent and target.box is not None else None
        previous_histogram = target.histogram if coherent else None

        def build(saliency: torch.Tensor, frames: torch.Tensor, edges: torch.Tensor | None,
                  previous: torch.Tensor | None) -> BoxScorer:
            return BoxScorer(
                saliency,
                frames,
                edges=edges,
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
                previous_box=None if previous is None else previous.view(1, 4),
                previous_histogram=previous_histogram,
            )

        # the band reaches band px outside a box (a fraction of its side: at most half of it), the edge
        # filter (Sobel 3x3, Canny's 5x5 blur and 3x3 gradient) 3 px further
        band = settings.band if settings.band_unit == "pixels" else settings.band * 0.5 * max(self._frame_size)
        edges = self._frame_edges(frame) if settings.spatial_gain != 0 else None
        return RegionScorer(build, fused, frame, previous_box, margin=band + 4.0, stride=settings.histogram_stride,
                            edges=edges)

    def _frame_edges(self, frame: torch.Tensor) -> torch.Tensor:
        """The frame's edge map (eq. 13), once per frame however many scorers (objects, restarts) use it."""
        if self._edges is None or self._edges[0] != self._frame_index:
            self._edges = (self._frame_index, edge_map(frame, self.config.likelihood.edges))
        return self._edges[1]

    def _remember(self, target: _Attention, box: torch.Tensor, scorer: BoxScorer) -> None:
        """Keep what the next frame's temporal coherence compares with: the box and its colour histogram."""
        target.box = box
        target.histogram = None
        if self.config.likelihood.histogram_gain > 0:
            target.histogram = scorer.histograms(box.view(1, 1, 4).double())[:, 0]

    def _start_filter(self, target: _Attention, box: torch.Tensor) -> None:
        settings = self.config.tracker
        target.filter = ParticleFilter(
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

    def _spread_particles(self, target: _Attention) -> None:
        """``attention.shift: filter``: the particles scattered uniformly over the frame, sizes about the lost
        box's, so that the next weights pull the filter onto the most salient object."""
        particles = target.filter.particles
        height, width = self._frame_size
        n = particles.shape[1]
        draw = torch.rand((1, n, 4), generator=self._generator, device=particles.device, dtype=particles.dtype)
        size = target.box[2:].to(particles) * torch.exp((draw[..., 2:] - 0.5) * 1.0)  # 0.6x .. 1.65x
        corner = draw[..., :2] * torch.tensor([width, height], device=particles.device, dtype=particles.dtype) - size / 2
        target.filter.particles = clamp_boxes(torch.cat([corner, size], dim=-1), self._frame_size, self.config.tracker.min_size)
        target.filter.weights = torch.full_like(target.filter.weights, 1.0 / n)

    def _others(self, target: _Attention) -> torch.Tensor | None:
        """The boxes the other objects hold, ``(M, 4)``, or None."""
        held = [o.box for o in self.objects if o is not target and o.filter is not None and o.box is not None]
        return torch.stack(held) if held else None

    def _whole_frame(self) -> torch.Tensor:
        height, width = self._frame_size
        return torch.tensor([0.0, 0.0, float(width), float(height)], device=self.device)

    # -- one object on one frame -------------------------------------------------------------------------
    def _establish(
        self, target: _Attention, frame: torch.Tensor, analysis: FrameSaliency, fused: torch.Tensor,
        box: torch.Tensor | None, events: list[dict],
    ) -> tuple[torch.Tensor, float, str]:
        """Start ``target`` on ``box`` or on the detection; its box, score and phase."""
        mine = self._own_map(fused, target)
        detected = box is None
        if detected:
            box = self.detect(frame, analysis, self._others(target))
        box = torch.as_tensor(box, dtype=torch.float32, device=self.device).reshape(4)
        if not detected and not torch.isfinite(box).all():
            raise ValueError(f"box: expected a finite start box (x, y, w, h), got {box.tolist()}")
        if not detected and (box[2:] < self.config.tracker.min_size).any():
            log.warning("start box %s is smaller than tracker.min_size = %g: grown to it", box.tolist(),
                        self.config.tracker.min_size)
        empty = detected and (not torch.isfinite(box).all() or (box[2:] <= 0).any())
        # after a loss, and for every object but the first, a new object must stand out (with per-frame
        # normalisation a frame of background alone still has a "most salient" region) and be more than a
        # fragment (one entering the frame)
        if not empty and detected and (target.held or target.id > 0):
            height, width = self._frame_size
            settings = self.config.attention
            empty = (
                pop_out(mine, box) < settings.min_contrast
                or float(box[2] * box[3]) < settings.min_area * height * width
            )
        if empty:
            if target.report is None:
                events.append(self._event(SEARCHING, target, reason="nothing salient"))
            target.report = target.report if target.report is not None else self._whole_frame()
            target.filter, target.box = None, None
            return target.report, 0.0, SEARCHING
        box, score = self._restart(target, box, mine, frame)
        # the level starts on the first frame followed: this frame's map may be fused with other weights
        target.level, target.low_frames = math.nan, 0
        if target.held:
            again = target.lost_box is not None and iou(box, target.lost_box).item() > 0.5
            events.append(self._event("reacquired" if again else "shifted", target, box=box))
            phase = SHIFTING
            target.settling = self.config.attention.settle_frames if detected else 0
        else:
            events.append(self._event("established", target, box=box))
            phase = ESTABLISHING
        target.held, target.report = True, None
        return box, score, phase

    def _follow(
        self, target: _Attention, frame: torch.Tensor, analysis: FrameSaliency, fused: torch.Tensor, events: list[dict]
    ) -> tuple[torch.Tensor, float, str]:
        """One filter step of a held object, then the attention check."""
        if target.settling > 0:
            settled = self._settle(target, frame, analysis, fused)
            if settled is not None:
                return settled
        mine = self._own_map(fused, target)
        scorer = self._scorer(mine, frame, target)
        box = target.filter.step(scorer)[0]
        scores = scorer.object_scores(torch.cat([box.view(1, 1, 4), target.filter.particles], 1))
        value, best = scores[0, 0].item(), scores[0, 1:].max().item()
        inside = fraction_inside(box, self._frame_size).item()
        settings = self.config.attention
        reason, target.low_frames = attention_check(value, best, inside, target.level, target.low_frames, settings)
        if reason is None:
            if not math.isfinite(target.level):
                target.level = value
            elif value >= settings.drop_ratio * target.level:
                target.level = settings.momentum * target.level + (1 - settings.momentum) * value
            self._remember(target, box, scorer)
            return box, value, SHIFTING if target.settling > 0 else FOLLOWING
        events.append(self._event("lost", target, reason=reason, box=box))
        target.lost_box = box
        if settings.shift == "filter":
            target.box = box
            self._spread_particles(target)
            scorer = self._scorer(mine, frame, target, coherent=False)
            target.filter.update(scorer(target.filter.particles))
            box = target.filter.estimate()[0]
            self._remember(target, box, scorer)
            value = scorer.object_scores(box.view(1, 1, 4)).item()
            target.level, target.low_frames = math.nan, 0
            again = iou(box, target.lost_box).item() > 0.5
            events.append(self._event("reacquired" if again else "shifted", target, box=box))
            return box, value, SHIFTING
        target.report, target.filter, target.box = box, None, None
        return self._establish(target, frame, analysis, fused, None, events)

    def _settle(
        self, target: _Attention, frame: torch.Tensor, analysis: FrameSaliency, fused: torch.Tensor
    ) -> tuple[torch.Tensor, float, str] | None:
        """Just after a shift the new object may still be entering the frame, and the filter, built to follow
        a box, barely changes its size: while settling, a detection that overlaps the box and is larger
        restarts the filter on it. ``None`` when there is none (the filter steps as usual)."""
        target.settling -= 1
        box = self.detect(frame, analysis, self._others(target))
        if not torch.isfinite(box).all() or iou(box, target.box).item() <= 0.1:
            return None
        if box[2] * box[3] <= target.box[2] * target.box[3]:  # not more of the object than the box holds
            return None
        mine = self._own_map(fused, target)
        if pop_out(mine, box) < self.config.attention.min_contrast:
            return None
        box, score = self._restart(target, box, mine, frame)
        return box, score, SHIFTING

    def _restart(self, target: _Attention, box: torch.Tensor, mine: torch.Tensor, frame: torch.Tensor) -> tuple[torch.Tensor, float]:
        """A new filter on ``box`` (clamped to the frame and the minimum size): the box and its F."""
        box = clamp_boxes(box, self._frame_size, self.config.tracker.min_size)
        self._start_filter(target, box)
        scorer = self._scorer(mine, frame, target, coherent=False)
        self._remember(target, box, scorer)
        return box, scorer.object_scores(box.view(1, 1, 4)).item()

    def _scene_cut(self, analysis: FrameSaliency) -> bool:
        """A cut: the frame differs from the previous one by over ``attention.cut_ratio`` times the median of
        the last frames' differences (and by at least ``cut_min``); camera motion raises the median with it."""
        settings = self.config.attention
        change = math.nan if analysis.change is None else float(analysis.change[0])
        if not math.isfinite(change):
            return False
        history = sorted(self._changes)
        self._changes.append(change)
        if settings.shift == "none" or settings.cut_ratio <= 0 or len(history) < CUT_HISTORY // 3:
            return False
        median = history[len(history) // 2]
        if change < settings.cut_min or change < settings.cut_ratio * median:
            return False
        self._changes.clear()
        return True

    def _own_map(self, fused: torch.Tensor, target: _Attention) -> torch.Tensor:
        others = self._others(target)
        if others is None:
            return fused
        return suppress_boxes(fused, others, self.config.attention.suppress_enlarge)

    def _event(self, kind: str, target: _Attention, **details) -> dict:
        event = {"frame": self._frame_index, "event": kind, "object": target.id}
        for key, value in details.items():
            event[key] = [round(v, 2) for v in value.tolist()] if isinstance(value, torch.Tensor) else value
        log.info("frame %d: object %d %s%s", self._frame_index + 1, target.id, kind,
                 f" ({details['reason']})" if "reason" in details else "")
        return event

    def _frame_step(
        self, frame: torch.Tensor, analysis: FrameSaliency, starts: list[torch.Tensor | None] | None
    ) -> TrackStep:
        """Every object on one frame; ``starts`` (on init) the given start box of each object or None."""
        primary = self.objects[0]
        fused, feature_set, weights = self.fuse(analysis, primary.box if primary.filter is not None else None)
        events: list[dict] = []
        results = []
        cut = starts is None and self._scene_cut(analysis)
        for index, target in enumerate(self.objects):
            if cut and target.filter is not None:  # the scene changed under every held object
                events.append(self._event("lost", target, reason=SCENE_CUT, box=target.box))
                target.lost_box, target.report, target.filter, target.box = target.box, target.box, None, None
            if starts is not None:
                results.append(self._establish(target, frame, analysis, fused, starts[index], events))
            elif target.filter is None:
                results.append(self._establish(target, frame, analysis, fused, None, events))
            else:
                results.append(self._follow(target, frame, analysis, fused, events))
        self._previous_frame = frame[0]
        boxes = torch.stack([r[0] for r in results]).cpu()
        step = TrackStep(
            boxes[0], results[0][1], results[0][2], feature_set, weights,
            boxes=boxes, scores=[r[1] for r in results], phases=[r[2] for r in results], events=events,
        )
        self._frame_index += 1
        return step

    # -- streaming API -----------------------------------------------------------------------------------
    def init(
        self, frame: torch.Tensor, box: torch.Tensor | None = None, analysis: FrameSaliency | None = None
    ) -> TrackStep:
        """Start on ``frame`` ``(3, H, W)``.

        Args:
            frame: the first frame.
            box: ``(4,)`` the start box of object 0, or ``(K', 4)`` of the first K' objects (``init:
                groundtruth``); the other objects start from the detection.
            analysis: the frame's maps when already computed.

        Resets the random generator to the config's seed. When nothing is salient the objects search, and the
        detection is retried on every later frame (``step``).
        """
        frame = _as_batch(frame).to(self.device)
        self._frame_size = tuple(frame.shape[-2:])
        self._generator = torch.Generator(device=self.device).manual_seed(self.config.seed)
        self._frame_index = 0
        self._edges = None
        self._changes.clear()
        self.objects = [_Attention(k) for k in range(self.config.tracker.objects)]
        starts: list[torch.Tensor | None] = [None] * len(self.objects)
        if box is not None:
            given = torch.as_tensor(box, dtype=torch.float32).reshape(-1, 4)
            if len(given) > len(self.objects):
                raise ValueError(f"box: got {len(given)} start boxes for tracker.objects = {len(self.objects)}")
            for index, start in enumerate(given):
                starts[index] = start
        if analysis is None:
            analysis = self.analyse(frame)
        return self._frame_step(frame, analysis, starts)

    def step(self, frame: torch.Tensor, analysis: FrameSaliency | None = None) -> TrackStep:
        """Track one more frame ``(3, H, W)``; ``analysis`` passes its maps when already computed (they must
        have been computed with the previous frame as ``previous``)."""
        if self._frame_size is None:
            raise RuntimeError("SalientTracker.step called before init")
        frame = _as_batch(frame).to(self.device)
        if tuple(frame.shape[-2:]) != self._frame_size:
            raise ValueError(f"frame: expected size {self._frame_size}, got {tuple(frame.shape[-2:])}")
        if analysis is None:
            analysis = self.analyse(frame, self._previous_frame)
        return self._frame_step(frame, analysis, None)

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
            init_box: ``(4,)`` (or ``(K', 4)``) overrides the start box.
            progress: called with the number of frames done after each frame (a progress bar's update).

        Returns:
            :class:`TrackResult` with one row per frame.
        """
        if init_box is None:
            init_box = self.initial_box(clip)
        steps, seconds = [], []
        batches = _batches(clip, self.config.tracker.batch_frames)
        frames = next(batches, None)
        # the maps of the next batch are computed in a second thread while this batch is filtered: the filter's
        # many small ops leave a core idle that the maps' big ones can use (same results: nothing is shared
        # but the stateless feature operators)
        with ThreadPoolExecutor(max_workers=1, thread_name_prefix="saliency") as pool:
            pending = None if frames is None else pool.submit(self.analyse, frames, None)
            last = time.perf_counter()
            while frames is not None:
                batch = pending.result()
                upcoming = next(batches, None)
                if upcoming is not None:
                    pending = pool.submit(self.analyse, upcoming, frames[-1])
                for index, frame in enumerate(frames):
                    analysis = batch.frame(index)
                    if not steps:
                        result = self.init(frame, init_box, analysis=analysis)
                    else:
                        result = self.step(frame, analysis=analysis)
                    steps.append(result)
                    now = time.perf_counter()  # wall time per frame: the first frame of a batch waits for its maps
                    seconds.append(now - last)
                    last = now
                    if progress is not None:
                        progress(len(steps))
                frames = upcoming
        return result_of_steps(steps, seconds)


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
