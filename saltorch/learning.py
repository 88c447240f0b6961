"""The tracker made differentiable end to end, so its parameters can be fitted by gradient descent.

:class:`LearnableTracker` is the differentiable twin of :class:`saltorch.tracker.SalientTracker` run with
``fusion.weighting: fixed`` and ``fusion.selection: static``: the same fusion (:func:`~saltorch.fusion.fuse_maps`),
the same particle scores (eqs. 12-14, 16: :mod:`saltorch.likelihood`'s functions on integral images) and the
same filter order (:func:`~saltorch.filter.differentiable_step`), with two changes that let gradients through:

* resampling is soft (:func:`~saltorch.filter.soft_resample`, Karkus et al. 2018) instead of systematic;
* the random walk is reparameterised: its standard normal draws are made up front (:func:`draw_noise`), so a
  fixed generator makes the whole track a deterministic, differentiable function of the parameters.

Its ``nn.Parameter``\\ s: the fusion weights (``fusion_logits``, softmax: on the simplex), the particle-weight
gains ``a``, ``b``, ``beta1``, ``beta2`` and the random-walk scale (each the log of a positive value).
:func:`tracking_loss` compares a track with the ground truth (``1 - IoU`` or the centre error), and
:meth:`LearnableTracker.config_overrides` hands the fitted values back to the plain tracker as config keys.

Shapes: feature maps ``(T, K, H, W)``, frames ``(T, 3, H, W)``, boxes ``(T, 4)``; inside the filter, particles
``(1, N, 4)`` (one clip, one filter).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from typing import NamedTuple

import torch
import torch.nn as nn

from saltorch.config import Config
from saltorch.features.histogram import chi_square_distance
from saltorch.filter import ESTIMATORS, check_alpha, clamp_boxes, differentiable_step, random_walk
from saltorch.fusion import fuse_maps
from saltorch.likelihood import (
    PARTICLE_WEIGHTS,
    box_histograms,
    color_integral_histogram,
    displacement,
    edge_map,
    integral_image,
    object_description,
    spatial_coherence,
)
from saltorch.metrics import center_error, iou

__all__ = [
    "LOSSES",
    "ClipInputs",
    "FilterState",
    "LearnableTracker",
    "NoiseDraws",
    "draw_noise",
    "tracking_loss",
]

LOSSES = ("iou", "center")

# frames per colour integral histogram call in prepare(): bounds the scatter's index buffer
_HISTOGRAM_CHUNK = 16


class NoiseDraws(NamedTuple):
    """Every random number of one track, drawn up front.

    ``walk`` ``(T, 1, N, 4)`` standard normal: ``walk[0]`` spreads the particles around the start box,
    ``walk[t]`` is frame t's random walk; ``offsets`` ``(T, 1, 1)`` uniform: frame t's systematic resampling
    offset (``offsets[0]`` unused).
    """

    walk: torch.Tensor
    offsets: torch.Tensor


def draw_noise(
    num_frames: int, num_particles: int, generator: torch.Generator | None = None, device: torch.device | str = "cpu"
) -> NoiseDraws:
    """The draws of a ``num_frames`` track of ``num_particles``, in the plain filter's order and dtype.

    :class:`~saltorch.filter.ParticleFilter` takes, from one generator, a walk for its start, then per frame
    a resampling offset and a walk, all float32 (the tracker's boxes); drawing the same sequence here makes
    :class:`LearnableTracker` with ``alpha = 1`` move its particles as the plain tracker does for the same
    seed. The draws are made on the generator's device and moved to ``device``.
    """
    if num_frames < 1 or num_particles < 1:
        raise ValueError(f"num_frames, num_particles: expected >= 1, got {num_frames}, {num_particles}")
    source = generator.device if generator is not None else torch.device("cpu")
    walk = torch.empty(num_frames, 1, num_particles, 4, device=source)
    offsets = torch.zeros(num_frames, 1, 1, device=source)
    walk[0] = torch.randn(1, num_particles, 4, generator=generator, device=source)
    for t in range(1, num_frames):
        offsets[t] = torch.rand(1, 1, generator=generator, device=source)
        walk[t] = torch.randn(1, num_particles, 4, generator=generator, device=source)
    return NoiseDraws(walk.to(device), offsets.to(device))


class ClipInputs(NamedTuple):
    """One clip's per-frame look-up tables, built once by :meth:`LearnableTracker.prepare`.

    ``object_integral`` ``(T, 1, H + 1, W + 1)`` float64: the integral image of the squared fused map (it
    carries the gradient of the fusion weights and of any learned map); ``edge_integral`` the same shape,
    of the edge map; ``histogram_integral`` ``(T, K, H' + 1, W' + 1)`` the colour integral histograms.
    """

    object_integral: torch.Tensor
    edge_integral: torch.Tensor
    histogram_integral: torch.Tensor


class FilterState(NamedTuple):
    """What one frame hands the next: ``particles`` ``(1, N, 4)``, ``weights`` ``(1, N)``, the estimate
    ``previous_box`` ``(1, 4)`` and its colour histogram ``previous_histogram`` ``(1, K)``."""

    particles: torch.Tensor
    weights: torch.Tensor
    previous_box: torch.Tensor
    previous_histogram: torch.Tensor


def _positive_log(values: Sequence[float] | float, name: str) -> torch.Tensor:
    tensor = torch.as_tensor(values, dtype=torch.float64).flatten()
    if not torch.isfinite(tensor).all() or (tensor <= 0).any():
        raise ValueError(f"{name}: expected positive finite values (it is learned in log space), got {tensor.tolist()}")
    return tensor.log()


class LearnableTracker(nn.Module):
    """The differentiable twin of :class:`saltorch.tracker.SalientTracker`: same maps, scores and filter,
    with learnable parameters, soft resampling and reparameterised noise (see the module docstring).

    It matches the plain tracker run with ``fusion.weighting: fixed`` (the fusion weights are the learned
    ones on every frame; the saliency-ratio weights of eq. 11 would leave them nothing to do once a box
    exists) and ``fusion.selection: static`` (the maps it is given), from the ground-truth start box.

    Parameters (``nn.Parameter``, float64):

    * ``fusion_logits`` ``(K,)``: fusion weights ``softmax(fusion_logits)`` (:attr:`fusion_weights`);
    * ``log_object_gain``, ``log_spatial_gain``, ``log_displacement_gain``, ``log_histogram_gain``: ``a``,
      ``b``, ``beta1``, ``beta2`` of eqs. 14, 16 (``exp``: positive, and a step changes them by a ratio,
      which suits gains of 5 to 60);
    * ``log_motion_noise`` ``(4,)``: the random-walk scale of x, y, w, h (fractions of the box size).

    Args:
        fusion_weights: initial fusion weights, one per map, > 0 (normalised; the paper's 0.3 / 0.45 / 0.25).
        object_gain, spatial_gain, displacement_gain, histogram_gain: initial gains, > 0.
        motion_noise: initial random-walk scale, 4 values > 0.
        num_particles: N.
        alpha: :func:`~saltorch.filter.soft_resample`'s mixture weight, in [0, 1] (1: hard, no gradient
            through the weights).
        min_size: smallest box side, pixels.
        form: a key of :data:`~saltorch.likelihood.PARTICLE_WEIGHTS`.
        band, band_unit, inside_only: the border band of eq. 13.
        edge_method: ``"sobel"`` (differentiable) or ``"canny"``.
        histogram_bins, histogram_stride, soft_histograms: the colour integral histogram.
        displacement_scale: ``"box"`` or ``"pixels"``.
        estimator: ``"mean"`` (differentiable) or ``"best"``.

    Example:
        >>> tracker = LearnableTracker(num_particles=16)
        >>> maps, frames = torch.rand(4, 3, 24, 32), torch.rand(4, 3, 24, 32)
        >>> boxes = tracker(maps, frames, torch.tensor([8.0, 6.0, 10.0, 8.0]), torch.Generator().manual_seed(0))
        >>> boxes.shape, [round(w, 2) for w in tracker.fusion_weights.tolist()]
        (torch.Size([4, 4]), [0.3, 0.45, 0.25])
    """

    def __init__(
        self,
        fusion_weights: Sequence[float] = (0.3, 0.45, 0.25),
        object_gain: float = 40.0,
        spatial_gain: float = 10.0,
        displacement_gain: float = 5.0,
        histogram_gain: float = 60.0,
        motion_noise: Sequence[float] = (0.08, 0.08, 0.005, 0.005),
        *,
        num_particles: int = 100,
        alpha: float = 0.5,
        min_size: float = 4.0,
        form: str = "exponential",
        band: float = 2.0,
        band_unit: str = "pixels",
        inside_only: bool = False,
        edge_method: str = "sobel",
        histogram_bins: int = 4,
        histogram_stride: int = 2,
        soft_histograms: bool = False,
        displacement_scale: str = "box",
        estimator: str = "mean",
    ) -> None:
        super().__init__()
        weights = torch.as_tensor(fusion_weights, dtype=torch.float64)
        self.fusion_logits = nn.Parameter(_positive_log(weights / weights.sum(), "fusion_weights"))
        self.log_object_gain = nn.Parameter(_positive_log(object_gain, "object_gain")[0])
        self.log_spatial_gain = nn.Parameter(_positive_log(spatial_gain, "spatial_gain")[0])
        self.log_displacement_gain = nn.Parameter(_positive_log(displacement_gain, "displacement_gain")[0])
        self.log_histogram_gain = nn.Parameter(_positive_log(histogram_gain, "histogram_gain")[0])
        noise = _positive_log(motion_noise, "motion_noise")
        if noise.numel() != 4:
            raise ValueError(f"motion_noise: expected 4 values (x, y, w, h), got {list(motion_noise)}")
        self.log_motion_noise = nn.Parameter(noise)
        if isinstance(num_particles, bool) or not isinstance(num_particles, int) or num_particles < 1:
            raise ValueError(f"num_particles: expected an integer >= 1, got {num_particles!r}")
        check_alpha(alpha)
        for name, value, allowed in (
            ("form", form, tuple(PARTICLE_WEIGHTS)),
            ("estimator", estimator, tuple(ESTIMATORS)),
            ("band_unit", band_unit, ("pixels", "fraction")),
            ("edge_method", edge_method, ("sobel", "canny")),
            ("displacement_scale", displacement_scale, ("box", "pixels")),
        ):
            if value not in allowed:
                raise ValueError(f"{name}: expected one of {allowed}, got {value!r}")
        self.num_particles, self.alpha, self.min_size = num_particles, float(alpha), float(min_size)
        self.form, self.band, self.band_unit, self.inside_only = form, float(band), band_unit, bool(inside_only)
        self.edge_method, self.histogram_bins, self.histogram_stride = edge_method, histogram_bins, histogram_stride
        self.soft_histograms, self.displacement_scale = bool(soft_histograms), displacement_scale
        self.estimator = estimator
        self._compiled_step = None

    def compile_step(self, **options):
        """Run :meth:`step` through ``torch.compile(step, **options)`` from now on (``forward`` uses it, with
        or without grad); returns the compiled step. It compiles on the first call, for the shapes it sees."""
        self._compiled_step = torch.compile(self.step, **options)
        return self._compiled_step

    # -- the parameters as the plain tracker reads them ------------------------------------------------
    @property
    def fusion_weights(self) -> torch.Tensor:
        """``(K,)`` on the simplex."""
        return torch.softmax(self.fusion_logits, dim=0)

    @property
    def gains(self) -> dict[str, torch.Tensor]:
        """``{"a", "b", "beta1", "beta2"}`` as 0-dim tensors (differentiable)."""
        return {
            "a": self.log_object_gain.exp(),
            "b": self.log_spatial_gain.exp(),
            "beta1": self.log_displacement_gain.exp(),
            "beta2": self.log_histogram_gain.exp(),
        }

    @property
    def motion_noise(self) -> torch.Tensor:
        """``(4,)`` random-walk scale of x, y, w, h."""
        return self.log_motion_noise.exp()

    @classmethod
    def from_config(cls, config, **kwargs) -> LearnableTracker:
        """Initial values and settings from a :class:`~saltorch.config.Config` (``fusion``, ``likelihood``,
        ``tracker``); ``kwargs`` override them (e.g. ``alpha=0.5``). The fusion weights are
        ``fusion.weights`` with ``fusion.learned.weight`` appended when a learned map is configured (the
        order of :class:`~saltorch.fusion.StaticSaliency`'s maps)."""
        fusion, likelihood, tracker = config.fusion, config.likelihood, config.tracker
        weights = list(fusion.weights)
        learned = getattr(fusion, "learned", None)
        if learned is not None and learned.module is not None:
            weights.append(learned.weight)
        settings = dict(
            fusion_weights=weights,
            object_gain=likelihood.object_gain,
            spatial_gain=likelihood.spatial_gain,
            displacement_gain=likelihood.displacement_gain,
            histogram_gain=likelihood.histogram_gain,
            motion_noise=tracker.motion_noise,
            num_particles=tracker.particles,
            min_size=tracker.min_size,
            form=likelihood.form,
            band=likelihood.band,
            band_unit=likelihood.band_unit,
            edge_method=likelihood.edges,
            histogram_bins=likelihood.histogram_bins,
            histogram_stride=likelihood.histogram_stride,
            estimator=tracker.estimate,
        )
        settings.update(kwargs)
        return cls(**settings)

    def learned_values(self) -> dict[str, list[float] | float]:
        """The current values as plain numbers, keyed like the config: ``fusion.weights``,
        ``likelihood.object_gain``, ..., ``tracker.motion_noise``."""
        with torch.no_grad():
            gains = {k: float(v) for k, v in self.gains.items()}
            return {
                "fusion.weights": [float(w) for w in self.fusion_weights],
                "likelihood.object_gain": gains["a"],
                "likelihood.spatial_gain": gains["b"],
                "likelihood.displacement_gain": gains["beta1"],
                "likelihood.histogram_gain": gains["beta2"],
                "tracker.motion_noise": [float(v) for v in self.motion_noise],
            }

    def config_overrides(self, config=None) -> list[str]:
        """The learned values as ``key=value`` overrides for :func:`~saltorch.config.load_config` (and so for
        the plain tracker). With a learned map configured, its weight goes to ``fusion.learned.weight``.
        Values are clipped into the config's allowed ranges (the bounds of ``config``'s fields, the defaults'
        when None) so the overrides always load."""
        config = Config() if config is None else config
        values = self.learned_values()
        weights = values["fusion.weights"]
        names = len(config.fusion.weights)
        if len(weights) == names + 1:
            values["fusion.weights"], values["fusion.learned.weight"] = weights[:names], weights[names]
        lines = []
        for key, value in values.items():
            low, high = _bounds(config, key)
            if isinstance(value, list):
                text = "[" + ", ".join(repr(_clip(v, low, high)) for v in value) + "]"
            else:
                text = repr(_clip(value, low, high))
            lines.append(f"{key}={text}")
        return lines

    # -- one clip ----------------------------------------------------------------------------------------
    def frame_tables(self, frames: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """The look-up tables that depend on the frames ``(T, 3, H, W)`` alone: the edge integral image and
        the colour integral histograms (:class:`ClipInputs`). No parameter enters them, so a training loop
        builds them once per clip and passes them to every :meth:`forward` (``tables=``)."""
        if frames.dim() != 4 or frames.shape[1] != 3:
            raise ValueError(f"frames: expected (T, 3, H, W) RGB, got {tuple(frames.shape)}")
        edge_integral = integral_image(edge_map(frames, self.edge_method))
        chunks = [
            color_integral_histogram(chunk, self.histogram_bins, self.histogram_stride, soft=self.soft_histograms)
            for chunk in frames.split(_HISTOGRAM_CHUNK)
        ]
        return edge_integral, torch.cat(chunks).contiguous(memory_format=torch.channels_last)

    def prepare(
        self, maps: torch.Tensor, frames: torch.Tensor, tables: tuple[torch.Tensor, torch.Tensor] | None = None
    ) -> ClipInputs:
        """The per-frame look-up tables of a clip: maps ``(T, K, H, W)`` fused with :attr:`fusion_weights`
        (in the graph), edges and colour histograms of frames ``(T, 3, H, W)`` (``tables``: those of
        :meth:`frame_tables`, already built)."""
        if maps.dim() != 4 or maps.shape[1] != self.fusion_logits.numel():
            raise ValueError(
                f"maps: expected (T, K={self.fusion_logits.numel()}, H, W), one map per fusion weight, "
                f"got {tuple(maps.shape)}"
            )
        if frames.dim() != 4 or frames.shape[1] != 3 or frames.shape[0] != maps.shape[0] or frames.shape[-2:] != maps.shape[-2:]:
            want = (maps.shape[0], 3, *maps.shape[-2:])
            raise ValueError(f"frames: expected {want} like the maps, got {tuple(frames.shape)}")
        fused = fuse_maps(maps, self.fusion_weights.to(maps.dtype))
        object_integral = integral_image(fused * fused)
        edge_integral, histogram_integral = self.frame_tables(frames) if tables is None else tables
        if edge_integral.shape != object_integral.shape or histogram_integral.shape[0] != maps.shape[0]:
            raise ValueError(
                f"tables: expected the frame_tables of these frames, got edges {tuple(edge_integral.shape)} for "
                f"maps {tuple(maps.shape)}"
            )
        return ClipInputs(object_integral, edge_integral, histogram_integral)

    def initial_state(self, inputs: ClipInputs, start_box: torch.Tensor, walk: torch.Tensor) -> FilterState:
        """The filter on frame 0: every particle at ``start_box`` ``(4,)`` spread by one walk ``(1, N, 4)``
        (as :class:`~saltorch.filter.ParticleFilter` starts), uniform weights, the start box's histogram."""
        integral = inputs.object_integral
        frame_size = (integral.shape[-2] - 1, integral.shape[-1] - 1)
        start_box = start_box.to(device=integral.device, dtype=torch.float64).view(1, 4)
        start = clamp_boxes(start_box, frame_size, self.min_size)
        particles = start.unsqueeze(1).expand(1, self.num_particles, 4)
        particles = random_walk(particles, self.motion_noise, frame_size, self.min_size, draws=walk.to(start))
        weights = torch.full((1, self.num_particles), 1.0 / self.num_particles, dtype=torch.float64, device=start.device)
        histogram = box_histograms(inputs.histogram_integral[:1], start_box.view(1, 1, 4), self.histogram_stride)[:, 0]
        return FilterState(particles, weights, start_box, histogram)

    def step(
        self,
        state: FilterState,
        object_integral: torch.Tensor,
        edge_integral: torch.Tensor,
        histogram_integral: torch.Tensor,
        walk: torch.Tensor,
        offset: torch.Tensor,
    ) -> tuple[FilterState, torch.Tensor]:
        """One frame: the integral images of frame t (``(1, C, H + 1, W + 1)`` each), its walk draws
        ``(1, N, 4)`` and resampling offset ``(1, 1)`` -> the new state and the estimate ``(1, 4)``.

        A pure tensor function (no host synchronisation, no random state): what ``torch.compile`` captures.
        """
        gains = self.gains
        frame_size = (object_integral.shape[-2] - 1, object_integral.shape[-1] - 1)

        def score(particles: torch.Tensor) -> torch.Tensor:
            object_score = object_description(object_integral, particles)
            spatial = spatial_coherence(edge_integral, particles, self.band, self.band_unit, self.inside_only)
            moved = displacement(particles, state.previous_box, self.displacement_scale)
            histograms = box_histograms(histogram_integral, particles, self.histogram_stride)
            chi2 = chi_square_distance(histograms, state.previous_histogram.unsqueeze(1), dim=-1)
            temporal = gains["beta1"] * moved + gains["beta2"] * chi2.to(moved.dtype)
            return PARTICLE_WEIGHTS[self.form](object_score, spatial, temporal, gains["a"], gains["b"])

        particles, weights, box = differentiable_step(
            state.particles,
            state.weights,
            score,
            self.motion_noise,
            frame_size,
            alpha=self.alpha,
            min_size=self.min_size,
            walk_draws=walk.to(state.particles),
            resample_offset=offset.to(state.weights),
            estimator=ESTIMATORS[self.estimator],
        )
        histogram = box_histograms(histogram_integral, box.unsqueeze(1), self.histogram_stride)[:, 0]
        return FilterState(particles, weights, box, histogram), box

    def forward(
        self,
        maps: torch.Tensor,
        frames: torch.Tensor,
        start_box: torch.Tensor,
        generator: torch.Generator | None = None,
        draws: NoiseDraws | None = None,
        tables: tuple[torch.Tensor, torch.Tensor] | None = None,
    ) -> torch.Tensor:
        """Track a clip from ``start_box``: boxes ``(T, 4)`` float64, row 0 the start box.

        Args:
            maps: ``(T, K, H, W)`` feature maps in [0, 1] (e.g. ``StaticSaliency.feature_maps`` without
                grad, plus learned maps with grad).
            frames: ``(T, 3, H, W)`` RGB in [0, 1].
            start_box: ``(4,)`` the first frame's box ``(x, y, w, h)``, positive size.
            generator: the source of :func:`draw_noise` when ``draws`` is None.
            draws: pre-drawn noise (:func:`draw_noise`), for a deterministic track.
            tables: :meth:`frame_tables` of ``frames``, when already built.
        """
        start_box = torch.as_tensor(start_box, dtype=torch.float64)
        if start_box.shape != (4,) or not torch.isfinite(start_box).all() or (start_box[2:] <= 0).any():
            raise ValueError(f"start_box: expected (4,) finite x, y, w, h with positive size, got {start_box.tolist()}")
        inputs = self.prepare(maps, frames, tables)
        frames_count = maps.shape[0]
        if draws is None:
            draws = draw_noise(frames_count, self.num_particles, generator, maps.device)
        if draws.walk.shape != (frames_count, 1, self.num_particles, 4) or draws.offsets.shape != (frames_count, 1, 1):
            raise ValueError(
                f"draws: expected walk (T={frames_count}, 1, N={self.num_particles}, 4) and offsets (T, 1, 1), "
                f"got {tuple(draws.walk.shape)} and {tuple(draws.offsets.shape)}"
            )
        walk, offsets = draws.walk.to(maps.device), draws.offsets.to(maps.device)
        state = self.initial_state(inputs, start_box, walk[0])
        step = self.step if self._compiled_step is None else self._compiled_step
        # one split, not T slices: a slice's backward writes a zero tensor of the whole clip's integral
        object_integrals = inputs.object_integral.split(1)
        edge_integrals, histogram_integrals = inputs.edge_integral.split(1), inputs.histogram_integral.split(1)
        boxes = [state.previous_box]
        for t in range(1, frames_count):
            state, box = step(
                state, object_integrals[t], edge_integrals[t], histogram_integrals[t], walk[t], offsets[t]
            )
            boxes.append(box)
        return torch.cat(boxes)


def _clip(value: float, low: float | None, high: float | None) -> float:
    return min(max(value, low if low is not None else value), high if high is not None else value)


def _bounds(config, key: str) -> tuple[float | None, float | None]:
    """The ``min`` / ``max`` metadata of a dotted config field (None, None where it has none)."""
    node, *path, last = key.split(".")
    section = getattr(config, node)
    for part in path:
        section = getattr(section, part)
    for item in dataclasses.fields(section):
        if item.name == last:
            return item.metadata.get("min"), item.metadata.get("max")
    return None, None


def tracking_loss(boxes: torch.Tensor, groundtruth: torch.Tensor, kind: str = "iou") -> torch.Tensor:
    """A clip's loss: the mean over its annotated frames of ``1 - IoU`` (``kind="iou"``) or of the centre
    error in pixels (``"center"``), continuous boxes (:func:`saltorch.metrics.iou`,
    :func:`~saltorch.metrics.center_error`).

    Frames whose ground truth has a NaN (target absent) are skipped; with none annotated the loss is 0.
    ``1 - IoU`` has no gradient while a box and its truth do not overlap; the centre error always has one.

    Args:
        boxes: ``(T, 4)`` the track; groundtruth: ``(T, 4)``.

    Returns:
        0-dim float64 tensor, differentiable in ``boxes``.

    Example:
        >>> truth = torch.tensor([[0.0, 0.0, 2.0, 2.0], [float("nan")] * 4])
        >>> tracking_loss(torch.tensor([[1.0, 0.0, 2.0, 2.0], [5.0, 5.0, 1.0, 1.0]]), truth).item()  # 1 - 1/3
        0.6666666666666667
    """
    if kind not in LOSSES:
        raise ValueError(f"kind: expected one of {LOSSES}, got {kind!r}")
    if boxes.dim() != 2 or boxes.shape[-1] != 4 or groundtruth.shape != boxes.shape:
        raise ValueError(
            f"boxes, groundtruth: expected both (T, 4), got {tuple(boxes.shape)} and {tuple(groundtruth.shape)}"
        )
    truth = groundtruth.to(device=boxes.device, dtype=torch.float64)
    present = torch.isfinite(truth).all(dim=-1)
    # a NaN truth row is replaced before the maths: masking afterwards would still send NaN gradients back
    truth = torch.where(present.unsqueeze(-1), truth, torch.ones_like(truth))
    per_frame = 1.0 - iou(boxes, truth) if kind == "iou" else center_error(boxes, truth)
    per_frame = torch.where(present, per_frame, torch.zeros_like(per_frame))
    return per_frame.sum() / present.sum().clamp(min=1)

