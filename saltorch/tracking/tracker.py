"""The salient-object tracker: saliency maps -> particle scores -> particle filter -> box -> attention check.

Two ways to drive it, giving the same track for the same seed:

* streaming, for live video: ``tracker.init(frame, box=None)`` then ``tracker.step(frame)`` per frame;
* batched, for a whole clip: ``tracker.run(clip)``, which computes the saliency maps ``batch_frames``
  frames at a time (the feature operators are batched over frames) and filters frame by frame;
  ``tracker.track_batches(batches)`` does the same for batches as they come (a live source's).

Per object, attention (establishing, following, shifting, searching, and the events of each) is a
:class:`~saltorch.tracking.attention.ObjectAttention`; the tracker schedules the frames' analysis, fuses the maps and
hands each object its :class:`~saltorch.tracking.attention.FrameView`.

``tracker.objects: K`` tracks K objects at once, one filter each; every object's saliency map has the boxes
the other objects hold zeroed (grown by ``attention.suppress_enlarge``), so two filters do not share an
object. Object 0 is the primary track (``TrackStep.box``, ``TrackResult.boxes``).
"""

from __future__ import annotations

import contextlib
import dataclasses
import logging
import math
import time
from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import ThreadPoolExecutor
from typing import NamedTuple

import torch
import torch.nn.functional as F
from kornia.color import rgb_to_grayscale

from saltorch.config import Config
from saltorch.errors import ConfigError
from saltorch.saliency.detection import SalientObjectDetector
from saltorch.saliency.features.histogram import quantize_field
from saltorch.saliency.fusion import (
    BOTH,
    FEATURE_SETS,
    MOTION,
    STATIC,
    MotionSaliency,
    StaticSaliency,
    adaptive_fuse,
    frame_difference_motion,
    fuse_maps,
    select_features,
)
from saltorch.tracking.attention import SCENE_CUT, FrameView, ObjectAttention, SceneCut, suppress_boxes
from saltorch.tracking.cores import available_cores, both, lent_core, may_lend, spare_core, spare_thread
from saltorch.tracking.filter import ParticleFilter
from saltorch.tracking.likelihood import RegionScorer, edge_map, joint_color_bins
from saltorch.tracking.protocol import (
    TrackResult,
    TrackStep,
    check_clip_start_box,
    check_start_box,
    result_of_steps,
    track_frames,
)
from saltorch.tracking.template import TemplateResponse

__all__ = ["FrameAhead", "FrameSaliency", "SalientTracker"]

log = logging.getLogger(__name__)

TARGET_ONLY = "target"  # a frame's feature set when it was tracked on the target map alone


class FrameSaliency(NamedTuple):
    """The feature maps of a batch of frames, before fusion.

    ``static`` ``(B, Ks, H, W)`` and ``motion`` ``(B, Km, H, W)`` hold the maps of the sets each frame uses
    (zeros for a set a frame does not use); ``selection`` ``(B,)`` the set codes of
    :func:`~saltorch.saliency.fusion.select_features` (``STATIC`` for a frame with no previous frame); ``change``
    ``(B,)`` the whole-frame mean difference from the previous frame (NaN without one).
    """

    static: torch.Tensor
    motion: torch.Tensor
    selection: torch.Tensor
    change: torch.Tensor | None = None

    def frame(self, index: int) -> FrameSaliency:
        return FrameSaliency(*(None if part is None else part[index : index + 1] for part in self))


class FrameAhead(NamedTuple):
    """A frame's work that no object's state enters, done in the reading thread while the frame before it is
    tracked (:meth:`SalientTracker.run` on a config whose maps are computed on demand).

    ``source``: the frame ``(3, H, W)`` as read; ``frame``: ``(1, 3, H, W)`` on the tracker's device; ``gray``,
    ``half_gray``: its grey levels and their 2x2 means; ``edges``: its edge map (eq. 13; None where the score
    has no spatial term); ``change``: the scene-cut test's mean difference from the frame read before it (None
    for the first frame read, or without the test: the step then takes it as it does); ``color_bins``: its
    joint bins at ``fusion.target.bins`` for the objects' colour models (None without them);
    ``histogram_bins``: its joint bins at ``likelihood.histogram_bins`` for eq. 14's colour integral histogram
    (None without its hard histograms).
    """

    source: torch.Tensor
    frame: torch.Tensor
    gray: torch.Tensor
    half_gray: torch.Tensor
    edges: torch.Tensor | None
    change: float | None
    color_bins: torch.Tensor | None
    histogram_bins: torch.Tensor | None = None


class SalientTracker:
    """Tracks the salient object(s) of a frame sequence: K objects (``tracker.objects``), one filter each.

    Every frame: the frame difference picks the static or the motion feature set (``fusion.selection``), the
    selected maps are fused with saliency-ratio weights from object 0's previous box (``fusion.weighting``),
    and every object's :class:`~saltorch.tracking.attention.ObjectAttention` steps its particle filter on the fused map
    with the other objects' boxes suppressed, checks whether its object is still there and, when it is lost,
    shifts (``attention.shift``, a policy of :data:`~saltorch.tracking.attention.SHIFT_POLICIES`). A track starts from
    the given box or the detection on the static maps with the fixed weights.

    Args:
        config: the resolved :class:`~saltorch.config.Config`; the tracker reads ``seed``, ``device``,
            ``features``, ``flow``, ``fusion``, ``detection``, ``likelihood``, ``tracker`` and ``attention``.
    """

    def __init__(self, config: Config) -> None:
        self.config = config
        self.device = _resolve_device(config.device)
        # fusion.learned adds a learned map (and its weight) after the hand-made ones
        self.static = StaticSaliency.from_config(config).to(self.device)
        if self.static.learned_map is not None and config.fusion.selection != "static":
            log.warning("fusion.learned joins the static set only: frames that select the motion set "
                        "(fusion.selection: %s) are fused without it", config.fusion.selection)
        self.motion = MotionSaliency.from_config(config).to(self.device)
        self.detector = SalientObjectDetector.from_config(config)
        self.scene_cut = SceneCut(config.attention)
        self.objects: list[ObjectAttention] = []
        self._frame_size: tuple[int, int] | None = None
        self._generator: torch.Generator | None = None
        self._previous_frame: torch.Tensor | None = None
        self._frame_index = 0
        self._edges: tuple[int, torch.Tensor] | None = None  # (frame index, its edge map)
        # (frame index, its grey levels (1, 1, H, W), and at half size): the scene-cut test and the edge map
        # share the one, the next frame's test reuses the other
        self._gray: tuple[int, torch.Tensor, torch.Tensor] | None = None
        self._adopted: tuple[int, FrameAhead] | None = None  # (frame index, its work read ahead)
        self._ahead: FrameAhead | None = None  # the frame read ahead that init or step is about to get
        self._spare: ThreadPoolExecutor | None = None  # the spare core lent to init and step outside run

    @property
    def filter(self) -> ParticleFilter | None:
        """Object 0's particle filter (``None`` while it searches)."""
        return self.objects[0].filter if self.objects else None

    # -- the maps of every frame -------------------------------------------------------------------------
    def analyze(self, frames: torch.Tensor, previous: torch.Tensor | None = None) -> FrameSaliency:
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
        analysis = self.analyze(frames, previous)
        return torch.cat([self.fuse(analysis.frame(i), None)[0] for i in range(len(frames))])

    def detect(self, frame: torch.Tensor, analysis: FrameSaliency, suppress: torch.Tensor | None = None) -> torch.Tensor:
        """Attention establishing on one frame ``(1, 3, H, W)``: the detected box ``(4,)``, NaN if nothing is
        salient. The detection runs on the static maps (computed here when the frame selected the motion
        set) with the fixed weights, the boxes ``suppress`` ``(M, 4)`` (held by other objects) zeroed."""
        static = analysis.static
        frame = frame.to(self.device)
        if int(analysis.selection[0]) == MOTION:
            with torch.no_grad():
                static = self.static.feature_maps(frame)
        if suppress is not None:
            static = suppress_boxes(static, suppress, self.config.attention.suppress_enlarge)
        return self.detector(static, frame, self.static.weights)[1][0]

    def _scorer(self, fused: torch.Tensor, frame: torch.Tensor, previous_box: torch.Tensor | None,
                previous_histogram: torch.Tensor | None, template: TemplateResponse | None = None) -> RegionScorer:
        """The particle score of one frame (eqs. 3, 12-16, and the template term beyond the paper) on the
        region the particles cover."""
        likelihood = self.config.likelihood
        edges = self._frame_edges(frame) if likelihood.spatial_gain != 0 else None
        ahead = self._ahead_of_this_frame()
        joint_bins = ahead.histogram_bins if ahead is not None and ahead.frame is frame else None
        return RegionScorer(fused, frame, likelihood, previous_box, previous_histogram, edges, template, joint_bins)

    def _frame_edges(self, frame: torch.Tensor) -> torch.Tensor:
        """The frame's edge map (eq. 13), once per frame however many scorers (objects, restarts) use it."""
        if self._edges is None or self._edges[0] != self._frame_index:
            self._edges = (self._frame_index, edge_map(self._frame_gray(frame)[0], self.config.likelihood.edges))
        return self._edges[1]

    def _frame_gray(self, frame: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """The grey levels ``(1, 1, H, W)`` of this frame ``(1, 3, H, W)``, and at half size (2x2 means), once
        per frame."""
        if self._gray is None or self._gray[0] != self._frame_index:
            self._gray = (self._frame_index, *_gray_levels(frame))
        return self._gray[1:]

    def _new_filter(self, box: torch.Tensor, frame_size: tuple[int, int]) -> ParticleFilter:
        return ParticleFilter.from_config(self.config, box.view(1, 4), frame_size, self._generator)

    def _others(self, target: ObjectAttention) -> torch.Tensor | None:
        """The boxes the other objects hold, ``(M, 4)``, or None."""
        held = [o.box for o in self.objects if o is not target and o.holds and o.box is not None]
        return torch.stack(held) if held else None

    @property
    def maps_on_demand(self) -> bool:
        """Whether the bottom-up maps are computed only on the frames that ask for them (a detection): when the
        target map replaces F (``fusion.target.mix: 1``) no object's map needs them every frame. An observer
        standing in for :meth:`fuse` (``run --save-maps``) keeps them on every frame."""
        return self.config.fusion.target.mix >= 1 and "fuse" not in self.__dict__

    def _change(self, frame: torch.Tensor, previous: torch.Tensor | None) -> float:
        """The whole-frame mean difference from the previous frame (the scene-cut test's), NaN without one. On
        frames tracked without the maps it is taken at half resolution (the smoothing halved with it): a cut
        changes the whole frame, and the full-size blur cost more than the rest of the scene-cut test. The
        previous frame's half-size grey is the one kept from its own step where it made one."""
        if previous is None or self.config.attention.cut_ratio <= 0:
            return math.nan
        ahead = self._ahead_of_this_frame()
        if ahead is not None and ahead.change is not None:
            return ahead.change
        kept = self._gray
        before = kept[2] if kept is not None and kept[0] == self._frame_index - 1 else _gray_levels(previous[None])[1]
        return self._half_size_change(before, self._frame_gray(frame)[1])

    def _half_size_change(self, before: torch.Tensor, after: torch.Tensor) -> float:
        settings = self.config.fusion
        with torch.no_grad():
            return float(frame_difference_motion(before, after, settings.band, settings.smoothing / 2)[1][0])

    @property
    def reads_ahead(self) -> bool:
        """Whether :meth:`run` reads frames ahead (:meth:`read_ahead`) on a config whose maps are computed on
        demand: where the torch threads (``threads``) leave one of this process's cores free. On the CPU the
        thread that reads ahead is then also the steps' spare core
        (:func:`~saltorch.tracking.cores.spare_core`), and ``init`` and ``step`` called outside ``run`` lend
        themselves one of their own. Beside two threads on two cores it made whole runs
        slower (the two threads' ops compete for the cores)."""
        return self.config.threads < available_cores()

    def read_ahead(self, frames: Iterable[torch.Tensor],
                   pool: ThreadPoolExecutor | None = None) -> Iterator[torch.Tensor]:
        """``frames`` ``(3, H, W)`` as they come, each read and given its :class:`FrameAhead` in a second
        thread while the tracker tracks the frame before it (:meth:`init` and :meth:`step` take that work
        when they get the frame yielded last): the frame's reading and decoding, grey levels, edge map,
        scene-cut change and colour bins cost about a fifth of a 640x360 frame's step at one thread, and the
        filter's many small ops leave a core idle for them. The same numbers as without: the same functions on
        the same frames. ``pool``: the one-thread executor to read in (:meth:`run` gives its spare core's);
        None: a thread of its own."""
        frames = iter(frames)

        def prepare_next(before: FrameAhead | None) -> FrameAhead | None:
            frame = next(frames, None)
            return None if frame is None else self._frame_ahead(frame, before)

        with contextlib.ExitStack() as stack:
            if pool is None:
                pool = stack.enter_context(spare_thread(self.config.threads, name="frames"))
            pending = pool.submit(prepare_next, None)
            try:
                while (ready := pending.result()) is not None:
                    pending = pool.submit(prepare_next, ready)
                    self._ahead = ready
                    yield ready.source
            finally:
                self._ahead = None

    def _frame_ahead(self, source: torch.Tensor, before: FrameAhead | None) -> FrameAhead:
        """The work on ``source`` that no object's state enters (``before``: that of the frame before it). The
        edge map on one side, the scene-cut change and the bins on the other: in two parts on a spare core
        where one is lent (a frame taken one at a time), in turn in the thread that reads ahead."""
        frame = _as_batch(source).to(self.device)
        gray, half_gray = _gray_levels(frame)
        likelihood = self.config.likelihood

        def edges() -> torch.Tensor | None:
            return edge_map(gray, likelihood.edges) if likelihood.spatial_gain != 0 else None

        def change_and_bins() -> tuple[float | None, torch.Tensor | None, torch.Tensor | None]:
            change = None
            if before is not None and self.config.attention.cut_ratio > 0 and before.frame.shape == frame.shape:
                change = self._half_size_change(before.half_gray, half_gray)
            target = self.config.fusion.target
            color_bins = quantize_field(frame, target.bins) if target.mix > 0 else None
            histogram_bins = None
            if likelihood.histogram_gain != 0 and not likelihood.soft_histograms:
                histogram_bins = joint_color_bins(frame, likelihood.histogram_bins)
            return change, color_bins, histogram_bins

        edge_map_of_frame, (change, color_bins, histogram_bins) = both(edges, change_and_bins)
        return FrameAhead(source, frame, gray, half_gray, edge_map_of_frame, change, color_bins, histogram_bins)

    def _take_ahead(self, frame: torch.Tensor, before: FrameAhead | None) -> tuple[torch.Tensor, FrameAhead | None]:
        """``frame`` as ``(1, 3, H, W)`` on the device, and its work done ahead where :meth:`read_ahead` did it.
        A frame not read ahead, with a spare core lent, has that work done now in two parts (``before``: the
        previous frame's)."""
        ahead = self._ahead
        if ahead is not None and ahead.source is frame:
            return ahead.frame, ahead
        if lent_core() is not None and self.maps_on_demand:
            ahead = self._frame_ahead(frame, before)
            return ahead.frame, ahead
        return _as_batch(frame).to(self.device), None

    @contextlib.contextmanager
    def _lent_own_core(self) -> Iterator[None]:
        """Where :meth:`run` would lend a spare core and none is lent (``init`` and ``step`` driven one frame
        at a time: a toolkit's adapter, a live source), lend the tracker's own for the call, one thread kept
        across calls (it ends with the tracker). The same numbers: only the wall time changes."""
        if not (may_lend() and self.maps_on_demand and self.reads_ahead and self.device.type == "cpu"):
            yield
            return
        if self._spare is None:
            self._spare = spare_thread(self.config.threads)
        with spare_core(self.config.threads, self._spare):
            yield

    def _models_ready(self) -> None:
        """Every object's template update that still runs on the spare core (:meth:`ObjectAttention.models_ready
        <saltorch.tracking.attention.ObjectAttention.models_ready>`) ended."""
        for target in self.objects:
            target.models_ready()

    def close(self) -> None:
        """End the thread of the spare core that ``init`` and ``step`` lent themselves (it also ends once the
        tracker is garbage-collected); a later call lends a new one. For a program that makes many trackers."""
        self._models_ready()
        spare, self._spare = self._spare, None
        if spare is not None:
            spare.shutdown()

    def _adopt(self, ahead: FrameAhead | None) -> None:
        """Keep the work done ahead on the current frame as this frame's (its caches' frame index)."""
        if ahead is None:
            return
        index = self._frame_index
        self._gray = (index, ahead.gray, ahead.half_gray)
        if ahead.edges is not None:
            self._edges = (index, ahead.edges)
        self._adopted = (index, ahead)

    def _ahead_of_this_frame(self) -> FrameAhead | None:
        adopted = self._adopted
        return adopted[1] if adopted is not None and adopted[0] == self._frame_index else None

    def _use_threads(self) -> None:
        """Track at ``config.threads`` torch threads (process-wide: torch has one intra-op pool): the boxes
        depend on the count, so the config owns it."""
        if torch.get_num_threads() != self.config.threads:
            torch.set_num_threads(self.config.threads)

    def _frame_step(
        self, frame: torch.Tensor, analysis: FrameSaliency, starts: list[torch.Tensor | None] | None
    ) -> TrackStep:
        """Every object on one frame; ``starts`` (on init) the given start box of each object or None."""
        primary = self.objects[0]
        previous_box, previous_frame = primary.box if primary.holds else None, self._previous_frame
        made: dict[str, object] = {}  # this frame's analysis and fusion, once asked for

        def frame_analysis() -> FrameSaliency:
            if "analysis" not in made:
                made["analysis"] = analysis if analysis is not None else self.analyze(frame, previous_frame)
            return made["analysis"]

        def fused_map() -> torch.Tensor:
            if "fused" not in made:
                made["fused"] = self.fuse(frame_analysis(), previous_box)
            return made["fused"][0]

        if analysis is not None:
            fused_map()
        events: list[dict] = []
        results = []
        if analysis is not None:
            change = math.nan if analysis.change is None else float(analysis.change[0])
        else:
            change = self._change(frame, previous_frame)
        cut = starts is None and self.scene_cut(change)
        ahead = self._ahead_of_this_frame()
        color_bins = None if ahead is None else ahead.color_bins

        def detect(suppress: torch.Tensor | None) -> torch.Tensor:
            return self.detect(frame, frame_analysis(), suppress)

        def scorer(saliency, previous_box, previous_histogram, template=None) -> RegionScorer:
            return self._scorer(saliency, frame, previous_box, previous_histogram, template)

        for index, target in enumerate(self.objects):
            # the others as they stand when this object's turn comes (earlier objects have moved)
            view = FrameView(frame, fused_map, self._others(target), self._frame_index, detect, scorer, color_bins)
            if cut and target.holds:  # the scene changed under every held object
                target.lose(view, SCENE_CUT, events)
            start = starts[index] if starts is not None else None
            results.append(target.on_frame(view, events, start, starting=starts is not None))
        self._previous_frame = frame[0]
        boxes = torch.stack([r[0] for r in results]).cpu()
        # frames whose maps nobody asked for were tracked on the target map alone
        _, feature_set, weights = made.get("fused", (None, TARGET_ONLY, {}))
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

        Resets the random generator to the config's seed and sets torch's threads to ``config.threads``
        (process-wide). When nothing is salient the objects search, and the
        detection is retried on every later frame (``step``).

        Raises:
            BadStartBox: a given box that is not finite, has no area, lies outside the frame or is at most
                1 px a side inside it (:func:`~saltorch.tracking.protocol.check_start_box`).
        """
        self._use_threads()
        with self._lent_own_core(), torch.inference_mode():
            step = self._init(frame, box, analysis)
        return _outside_inference_mode(step)

    def _init(self, frame: torch.Tensor, box: torch.Tensor | None, analysis: FrameSaliency | None) -> TrackStep:
        self._models_ready()  # an earlier track's last update: its exception is not lost with its objects
        frame, ahead = self._take_ahead(frame, None)
        self._frame_size = tuple(frame.shape[-2:])
        self._generator = torch.Generator(device=self.device).manual_seed(self.config.seed)
        self._frame_index = 0
        # a new track: nothing of an earlier one (its last frame, its grey) reaches this one's first maps
        self._previous_frame = self._edges = self._gray = self._adopted = None
        self._adopt(ahead)
        self.scene_cut.reset()
        self.objects = [ObjectAttention(k, self._new_filter, self.config) for k in range(self.config.tracker.objects)]
        starts: list[torch.Tensor | None] = [None] * len(self.objects)
        if box is not None:
            given = torch.as_tensor(box, dtype=torch.float32).reshape(-1, 4)
            if len(given) > len(self.objects):
                raise ValueError(f"box: got {len(given)} start boxes for tracker.objects = {len(self.objects)}")
            for index, start in enumerate(given):
                check_start_box(start, self._frame_size, f"box {index}" if len(given) > 1 else "box")
                starts[index] = start
        if analysis is None and not self.maps_on_demand:
            analysis = self.analyze(frame)
        return self._frame_step(frame, analysis, starts)

    def step(self, frame: torch.Tensor, analysis: FrameSaliency | None = None) -> TrackStep:
        """Track one more frame ``(3, H, W)``; ``analysis`` passes its maps when already computed (they must
        have been computed with the previous frame as ``previous``)."""
        if self._frame_size is None:
            raise RuntimeError("SalientTracker.step called before init")
        with self._lent_own_core(), torch.inference_mode():
            step = self._step(frame, analysis)
        return _outside_inference_mode(step)

    def _step(self, frame: torch.Tensor, analysis: FrameSaliency | None) -> TrackStep:
        adopted = self._adopted  # the previous frame's work ahead, for the scene-cut change
        before = adopted[1] if adopted is not None and adopted[0] == self._frame_index - 1 else None
        frame, ahead = self._take_ahead(frame, before)
        if tuple(frame.shape[-2:]) != self._frame_size:
            raise ValueError(f"frame: expected size {self._frame_size}, got {tuple(frame.shape[-2:])}")
        self._adopt(ahead)
        if analysis is None and not self.maps_on_demand:
            analysis = self.analyze(frame, self._previous_frame)
        return self._frame_step(frame, analysis, None)

    # -- batched API -------------------------------------------------------------------------------------
    def initial_box(self, clip) -> torch.Tensor | None:
        """The box the track starts from: frame 1's ground truth (moved by ``data.start_shift``) with
        ``tracker.init: groundtruth``, ``None`` (detect it) with ``saliency``. Raises ConfigError when the clip
        has no box on frame 1 to start from."""
        if self.config.tracker.init != "groundtruth":
            return None
        if clip.groundtruth is None or torch.isnan(clip.groundtruth[0]).any():
            raise ConfigError(
                f"tracker.init: got 'groundtruth', but {clip.name} has no ground-truth box on frame 1; "
                "allowed here: 'saliency'"
            )
        return clip.start_box(self.config.data.start_shift)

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
        if self.maps_on_demand:
            self._use_threads()
            if init_box is not None:
                check_clip_start_box(clip, init_box)
            if not self.reads_ahead:
                return track_frames(self, clip.frames(), init_box, progress)
            if self.device.type != "cpu":  # the ops go to the device's queue: a second thread would only wait
                return track_frames(self, self.read_ahead(clip.frames()), init_box, progress)
            # the thread that reads ahead is also the steps' spare core: one thread beside this one, not two
            with spare_core(self.config.threads) as pool:
                result = track_frames(self, self.read_ahead(clip.frames(), pool), init_box, progress)
                self._models_ready()  # the last frame's update, with its exception, before its core goes
                return result
        steps, seconds = [], []
        for step, elapsed in self.track_batches(_batches(clip, self.config.tracker.batch_frames), init_box):
            steps.append(step)
            seconds.append(elapsed)
            if progress is not None:
                progress(len(steps))
        return result_of_steps(steps, seconds)

    def track_batches(self, batches: Iterable[torch.Tensor],
                      init_box: torch.Tensor | None = None) -> Iterator[tuple[TrackStep, float]]:
        """Track frames that come in batches ``(B, 3, H, W)``, a clip's or a live source's as they are read:
        yield each frame's step and its wall seconds, in order (the first frame starts the track, from
        ``init_box`` where given, as :meth:`init` does).

        The maps of the next batch are computed in a second thread while this batch is filtered: the filter's
        many small ops leave a core idle that the maps' big ones can use (same results: nothing is shared but
        the stateless feature operators). So a frame's box comes once the batch after it is read. A frame's
        seconds run from the previous frame's box to its own (the first frame of a batch waits for its maps).
        With ``maps_on_demand`` no maps are computed ahead: each frame computes what it asks for.
        """
        self._use_threads()  # before the first batch's maps, computed in a second thread
        batches = iter(batches)
        frames = next(batches, None)
        first = True
        ahead = not self.maps_on_demand
        with ThreadPoolExecutor(max_workers=1, thread_name_prefix="saliency") as pool:
            pending = pool.submit(self.analyze, frames, None) if ahead and frames is not None else None
            last = time.perf_counter()
            while frames is not None:
                batch = None if pending is None else pending.result()
                upcoming = next(batches, None)
                if ahead and upcoming is not None:
                    pending = pool.submit(self.analyze, upcoming, frames[-1])
                for index, frame in enumerate(frames):
                    analysis = None if batch is None else batch.frame(index)
                    if first:
                        step = self.init(frame, init_box, analysis=analysis)
                    else:
                        step = self.step(frame, analysis=analysis)
                    first, now = False, time.perf_counter()
                    yield step, now - last
                    last = time.perf_counter()  # what the caller does with a step is not the tracker's time
                frames = upcoming


def _resolve_device(name: str) -> torch.device:
    try:
        device = torch.device(name)
    except RuntimeError:
        raise ConfigError(f"device: got {name!r}, allowed: 'cpu', 'cuda' or 'cuda:N'") from None
    if device.type == "cuda" and not torch.cuda.is_available():
        raise ConfigError(f"device: got {name!r}, but CUDA is not available here; allowed: 'cpu'")
    return device


def _gray_levels(frame: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """The grey levels ``(1, 1, H, W)`` of ``frame`` ``(1, 3, H, W)`` and their 2x2 means (grey first: 3x less
    to pool)."""
    with torch.no_grad():
        gray = rgb_to_grayscale(frame)
        return gray, F.avg_pool2d(gray, 2)


def _outside_inference_mode(step: TrackStep) -> TrackStep:
    """``step`` with its boxes copied out of inference mode, as a caller's own tensors (which it may update in
    place or take gradients through); the tracker's state stays in it."""
    boxes = step.boxes.clone()
    return dataclasses.replace(step, box=boxes[0], boxes=boxes)


def _as_batch(frame: torch.Tensor) -> torch.Tensor:
    if frame.dim() == 3:
        frame = frame.unsqueeze(0)
    if frame.dim() != 4 or frame.shape[:2] != (1, 3):
        raise ValueError(f"frame: expected (3, H, W) or (1, 3, H, W), got {tuple(frame.shape)}")
    return frame


def _batches(clip, batch_size: int) -> Iterator[torch.Tensor]:
    yield from clip.batches(batch_size)
