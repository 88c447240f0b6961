"""The tracker made differentiable end to end, so its parameters can be fitted by gradient descent.

:class:`LearnableTracker` is the differentiable twin of :class:`saltorch.tracking.tracker.SalientTracker` run with
``fusion.weighting: fixed`` and ``fusion.selection: static``: the same fusion
(:func:`~saltorch.saliency.fusion.fuse_maps`), the same particle scores (eqs. 12-14, 16:
:mod:`saltorch.tracking.likelihood`'s functions on integral images) and the same filter order
(:func:`~saltorch.tracking.filter.differentiable_step`), with two changes that let gradients through:

* resampling is soft (:func:`~saltorch.tracking.filter.soft_resample`, Karkus et al. 2018) instead of systematic;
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

from saltorch.boxes import center_error, iou
from saltorch.config import Config
from saltorch.saliency.features.histogram import quantize_field
from saltorch.saliency.fusion import StaticSaliency, fuse_maps
from saltorch.tracking.filter import (
    ESTIMATORS,
    RESAMPLERS,
    WALK_DRAWS,
    check_alpha,
    clamp_boxes,
    differentiable_step,
    resize_boxes,
    start_particles,
    systematic_resample,
)
from saltorch.tracking.likelihood import (
    ScoreTables,
    box_histograms,
    color_integral_histogram,
    edge_map,
    fused_square_coefficients,
    fused_square_integrals,
    integral_image,
    object_description,
    particle_log_likelihood,
)
from saltorch.tracking.protocol import StartBoxRequired, StepLoop, TrackResult, TrackStep
from saltorch.tracking.target import object_surround_likelihood, target_probability_map
from saltorch.tracking.template import CorrelationTemplate, TemplateResponse, sparse_rate

__all__ = [
    "LOSSES",
    "ClipInputs",
    "FilterState",
    "LearnableTracker",
    "NoiseDraws",
    "clip_to_bounds",
    "draw_noise",
    "field_bounds",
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
    num_frames: int, num_particles: int, generator: torch.Generator | None = None, device: torch.device | str = "cpu",
    walk_draws: str = "gaussian",
) -> NoiseDraws:
    """The draws of a ``num_frames`` track of ``num_particles``, in the plain filter's order and dtype.

    :class:`~saltorch.tracking.filter.ParticleFilter` takes, from one generator, a walk for its start, then per frame
    a resampling offset and a walk, all float32 (the tracker's boxes), the walk's made as ``walk_draws`` (a key of
    :data:`~saltorch.tracking.filter.WALK_DRAWS`, ``tracker.walk_draws``) makes them; drawing the same sequence here
    makes :class:`LearnableTracker` with ``alpha = 1`` move its particles as the plain tracker does for the same
    seed. The draws are made on the generator's device and moved to ``device``.
    """
    if num_frames < 1 or num_particles < 1:
        raise ValueError(f"num_frames, num_particles: expected >= 1, got {num_frames}, {num_particles}")
    if walk_draws not in WALK_DRAWS:
        raise ValueError(f"walk_draws: expected one of {', '.join(sorted(WALK_DRAWS))}, got {walk_draws!r}")
    source = generator.device if generator is not None else torch.device("cpu")
    draws = WALK_DRAWS[walk_draws](generator)
    walk = torch.empty(num_frames, 1, num_particles, 4, device=source)
    offsets = torch.zeros(num_frames, 1, 1, device=source)
    walk[0] = draws((1, num_particles, 4), source, torch.float32)
    for t in range(1, num_frames):
        offsets[t] = torch.rand(1, 1, generator=generator, device=source)
        walk[t] = draws((1, num_particles, 4), source, torch.float32)
    return NoiseDraws(walk.to(device), offsets.to(device))


class ClipInputs(NamedTuple):
    """One clip's per-frame look-up tables, built once by :meth:`LearnableTracker.prepare`.

    ``object_integral`` ``(T, 1, H + 1, W + 1)`` float64: the integral image of the squared fused map (it
    carries the gradient of the fusion weights and of any learned map); ``edge_integral`` the same shape,
    of the edge map; ``histogram_integral`` ``(T, K, H' + 1, W' + 1)`` the colour integral histograms.
    With ``object_weights`` ``(T, P)`` (the map tables of :meth:`LearnableTracker.map_tables`),
    ``object_integral`` is ``(T, P, H + 1, W + 1)``, what F^2's integral is made of, and the gradient of the
    fusion weights goes through the coefficients alone.
    """

    object_integral: torch.Tensor
    edge_integral: torch.Tensor
    histogram_integral: torch.Tensor
    object_weights: torch.Tensor | None = None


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


def _unit_logit(value: float, name: str) -> torch.Tensor:
    value = float(value)
    if not 0.0 < value < 1.0:
        raise ValueError(f"{name}: expected a value strictly between 0 and 1 (it is learned as a logit), got {value}")
    return torch.logit(torch.tensor(value, dtype=torch.float64))


class LearnableTracker(StepLoop, nn.Module):
    """The differentiable twin of :class:`saltorch.tracking.tracker.SalientTracker`: same maps, scores and filter,
    with learnable parameters, soft resampling and reparameterised noise (see the module docstring).

    It matches the plain tracker run with ``fusion.weighting: fixed`` (the fusion weights are the learned
    ones on every frame; the saliency-ratio weights of eq. 11 would leave them nothing to do once a box
    exists) and ``fusion.selection: static`` (the maps it is given), from the ground-truth start box.

    Parameters (``nn.Parameter``, float64), their initial values from the config:

    * ``fusion_logits`` ``(K,)``: fusion weights ``softmax(fusion_logits)`` (:attr:`fusion_weights`), from
      ``fusion.weights`` (and ``fusion.learned.weight`` when a learned map is configured: the order of
      :class:`~saltorch.saliency.fusion.StaticSaliency`'s maps);
    * ``log_object_gain``, ``log_spatial_gain``, ``log_displacement_gain``, ``log_histogram_gain``: ``a``,
      ``b``, ``beta1``, ``beta2`` of eqs. 14, 16 (``exp``: positive, and a step changes them by a ratio,
      which suits gains of 5 to 60), from the ``likelihood`` section; eq. 14's two only where the config's
      gain is not 0 (a term the config leaves out stays out, not learned);
    * ``log_motion_noise`` ``(4,)``: the random-walk scale of x, y, w, h (``tracker.motion_noise``; a component
      that is 0 there stays 0).

    Beyond the paper, the target-aware terms (``configs/target_aware.yaml``), each a parameter where its config
    turns it on:

    * ``mix_logit`` (``sigmoid``): ``fusion.target.mix``, where it is strictly between 0 and 1 (at 1 the plain
      tracker computes no bottom-up map, so a mix of 1 is kept as it is);
    * ``target_update_logit``: ``fusion.target.update``, the rate the colour model (``P(object | colour)``,
      learnt on the first box) blends in each estimate's;
    * ``log_template_gain``: ``likelihood.template_gain``, the correlation filter's response at each particle's
      centre in the score; ``template_update_logit``: ``template.update``, the filter's model rate;
    * ``reference_rate_logit``: ``likelihood.reference_rate`` with ``likelihood.reference: running``.

    The loss reaches the rates through the models' running means, the gains and the mix through the scores,
    and the estimates through the template's crops (its response is read in the window of the last estimate,
    and it learns in the window of each; the colour model's pixel counts pass no gradient). With
    ``template.scales > 1`` the
    estimate and the particles are resized by the template's best scale (a choice, without gradient, the size
    between the steps of ``template.scale_interpolation`` too), and
    with ``attention.confidence: template`` a frame the template is not confident of teaches no model, as in
    the plain tracker, but LCT's translation filter (``template.translation_frames: every``), which learns on
    every frame at the same rate and answers for the score while the other filter judges and sizes. Its
    searching and re-acquiring a lost target, DAT's distractor-aware model and the speed-adapted walk are not
    modelled (the last two are refused).

    The rest of the score (form, band, edges, histogram bins and stride) is the ``likelihood`` section's, the
    filter's N, ``min_size``, estimator and resampler the ``tracker`` section's.

    Args:
        config: a :class:`~saltorch.config.Config` (``None``: the defaults); gains and noise must be > 0.
        alpha: :func:`~saltorch.tracking.filter.soft_resample`'s mixture weight, in [0, 1] (1: hard, no gradient
            through the weights).

    It follows the tracker protocol too (``init(frame, box)``, ``step(frame)``, ``run(clip)``: the maps of
    each frame from :class:`~saltorch.saliency.fusion.StaticSaliency`, draws from the config's seed), so the
    evaluation can run it as it is.

    Example:
        >>> from saltorch.config import load_config
        >>> tracker = LearnableTracker(load_config(None, ["tracker.particles=16"]))
        >>> maps, frames = torch.rand(4, 3, 24, 32), torch.rand(4, 3, 24, 32)
        >>> boxes = tracker(maps, frames, torch.tensor([8.0, 6.0, 10.0, 8.0]), torch.Generator().manual_seed(0))
        >>> boxes.shape, [round(w, 2) for w in tracker.fusion_weights.tolist()]
        (torch.Size([4, 4]), [0.3, 0.45, 0.25])
    """

    def __init__(self, config: Config | None = None, *, alpha: float = 0.5) -> None:
        super().__init__()
        config = Config() if config is None else config
        self.config = config
        likelihood, tracker, fusion = config.likelihood, config.tracker, config.fusion
        weights = list(fusion.weights) + ([fusion.learned.weight] if fusion.learned.module is not None else [])
        weights = torch.as_tensor(weights, dtype=torch.float64)
        self.fusion_logits = nn.Parameter(_positive_log(weights / weights.sum(), "fusion.weights"))
        self.log_object_gain = nn.Parameter(_positive_log(likelihood.object_gain, "likelihood.object_gain")[0])
        self.log_spatial_gain = nn.Parameter(_positive_log(likelihood.spatial_gain, "likelihood.spatial_gain")[0])
        # eq. 14's terms: a gain of 0 is a term the config leaves out, which stays out (no parameter, not learned)
        if likelihood.displacement_gain != 0:
            self.log_displacement_gain = nn.Parameter(
                _positive_log(likelihood.displacement_gain, "likelihood.displacement_gain")[0]
            )
        if likelihood.histogram_gain != 0:
            self.log_histogram_gain = nn.Parameter(
                _positive_log(likelihood.histogram_gain, "likelihood.histogram_gain")[0]
            )
        noise = torch.as_tensor(tracker.motion_noise, dtype=torch.float64)
        if not torch.isfinite(noise).all() or (noise < 0).any() or not (noise > 0).any():
            raise ValueError(f"tracker.motion_noise: expected finite values >= 0, not all 0 (the positive ones are "
                             f"learned in log space), got {noise.tolist()}")
        # a component the walk leaves still (0: the size, where the scale search alone sizes the box) stays 0,
        # not learned; a plain attribute, not a buffer, so the parameters' state dict keeps its keys
        self._walked = noise > 0
        self.log_motion_noise = nn.Parameter(torch.where(self._walked, noise, torch.ones_like(noise)).log())
        self._target_aware_parameters(config)
        check_alpha(alpha)
        self.likelihood = likelihood
        self.num_particles, self.alpha, self.min_size = tracker.particles, float(alpha), float(tracker.min_size)
        self.estimator, self.resampler = ESTIMATORS[tracker.estimate], RESAMPLERS[tracker.resample]
        self._compiled_step = None
        self._stream: dict | None = None  # the protocol's state (init / step)

    def _target_aware_parameters(self, config: Config) -> None:
        """The parameters of the target-aware terms the config turns on (the class docstring)."""
        target, template, likelihood = config.fusion.target, config.template, config.likelihood
        if target.mix > 0 and target.distractors:
            raise ValueError("fusion.target.distractors: DAT's distractor-aware model is not in the twin; turn it "
                             "off to fit the others")
        if config.template.proposals > 0:
            raise ValueError("template.proposals: particles drawn about the correlation peak are not in the twin; "
                             "set it to 0 to fit")
        if config.template.mode_reach > 0:
            raise ValueError("template.mode_reach: MCPF's move of the particles to the response's modes is not in "
                             "the twin; set it to 0 to fit")
        if template.reliability != "none":
            raise ValueError("template.reliability: CSR-DCF's constrained filter is not in the twin; set it to none "
                             "to fit")
        if likelihood.displacement_frames != "every":
            raise ValueError("likelihood.displacement_frames: the displacement on doubted frames alone is not in the "
                             "twin; set it to every to fit")
        if template.context_weight != 0:
            raise ValueError("template.context_weight: CACF's context windows are not in the twin; set it to 0 to fit")
        if template.scales > 1 and template.scale_search != "windows":
            raise ValueError("template.scale_search: DSST's scale filter is not in the twin; set it to windows to fit")
        if config.tracker.walk_scale != "sides":
            raise ValueError("tracker.walk_scale: the walk on the mean side is not in the twin; set it to sides to fit")
        if config.tracker.motion != "random_walk":
            raise ValueError("tracker.motion: the constant-velocity drift is not in the twin; set it to random_walk to fit")
        if config.tracker.speed_noise_gain > 0:
            raise ValueError("tracker.speed_noise_gain: the speed-adapted walk is not in the twin; set it to 0 to fit")
        self.mix = float(target.mix)
        if 0 < self.mix < 1:
            self.mix_logit = nn.Parameter(_unit_logit(self.mix, "fusion.target.mix"))
        if self.mix > 0:
            self.target_update_logit = nn.Parameter(_unit_logit(target.update, "fusion.target.update"))
        self.by_template = config.attention.confidence == "template"
        self.uses_template = likelihood.template_gain > 0 or template.scales > 1 or self.by_template
        if likelihood.template_gain > 0:
            self.log_template_gain = nn.Parameter(_positive_log(likelihood.template_gain, "likelihood.template_gain")[0])
        if self.uses_template:
            self.template_update_logit = nn.Parameter(_unit_logit(template.update, "template.update"))
        self.reference = likelihood.reference
        if self.reference == "running":
            self.reference_rate_logit = nn.Parameter(_unit_logit(likelihood.reference_rate, "likelihood.reference_rate"))
        self.target_aware = self.mix > 0 or self.uses_template or self.reference != "last"

    def compile_step(self, **options):
        """Run :meth:`filter_step` through ``torch.compile(filter_step, **options)`` from now on (``forward`` uses it, with
        or without grad); returns the compiled step. It compiles on the first call, for the shapes it sees."""
        self._compiled_step = torch.compile(self.filter_step, **options)
        return self._compiled_step

    # -- the parameters as the plain tracker reads them ------------------------------------------------
    @property
    def fusion_weights(self) -> torch.Tensor:
        """``(K,)`` on the simplex."""
        return torch.softmax(self.fusion_logits, dim=0)

    @property
    def gains(self) -> dict[str, torch.Tensor]:
        """``{"a", "b", "beta1", "beta2"}`` as 0-dim tensors (differentiable), and ``"template"`` where the
        template's response is a term."""
        left_out = torch.zeros((), dtype=self.log_object_gain.dtype, device=self.log_object_gain.device)
        gains = {
            "a": self.log_object_gain.exp(),
            "b": self.log_spatial_gain.exp(),
            "beta1": self.log_displacement_gain.exp() if hasattr(self, "log_displacement_gain") else left_out,
            "beta2": self.log_histogram_gain.exp() if hasattr(self, "log_histogram_gain") else left_out,
        }
        if hasattr(self, "log_template_gain"):
            gains["template"] = self.log_template_gain.exp()
        return gains

    @property
    def target_mix(self) -> torch.Tensor | float:
        """``fusion.target.mix``: the learned one (0-dim tensor), or the config's where it is not learned."""
        return torch.sigmoid(self.mix_logit) if hasattr(self, "mix_logit") else self.mix

    @property
    def rates(self) -> dict[str, torch.Tensor]:
        """The learned model rates, 0-dim tensors keyed like the config (``fusion.target.update``,
        ``template.update``, ``likelihood.reference_rate``, those the config turns on)."""
        names = {"target_update_logit": "fusion.target.update", "template_update_logit": "template.update",
                 "reference_rate_logit": "likelihood.reference_rate"}
        return {key: torch.sigmoid(getattr(self, name)) for name, key in names.items() if hasattr(self, name)}

    @property
    def motion_noise(self) -> torch.Tensor:
        """``(4,)`` random-walk scale of x, y, w, h (0 where the config's walk leaves a component still)."""
        return self.log_motion_noise.exp() * self._walked.to(self.log_motion_noise)

    @classmethod
    def from_config(cls, config, **kwargs) -> LearnableTracker:
        """The twin of the plain tracker a :class:`~saltorch.config.Config` runs; ``kwargs``: ``alpha``."""
        return cls(config, **kwargs)

    def learned_values(self) -> dict[str, list[float] | float]:
        """The current values as plain numbers, keyed like the config: ``fusion.weights``,
        ``likelihood.object_gain``, ..., ``tracker.motion_noise``, and the target-aware terms' that are learned."""
        with torch.no_grad():
            gains = {k: float(v) for k, v in self.gains.items()}
            return {
                "fusion.weights": [float(w) for w in self.fusion_weights],
                "likelihood.object_gain": gains["a"],
                "likelihood.spatial_gain": gains["b"],
                "likelihood.displacement_gain": gains["beta1"],
                "likelihood.histogram_gain": gains["beta2"],
                "tracker.motion_noise": [float(v) for v in self.motion_noise],
                **({"likelihood.template_gain": gains["template"]} if "template" in gains else {}),
                **({"fusion.target.mix": float(self.target_mix)} if hasattr(self, "mix_logit") else {}),
                **{key: float(rate) for key, rate in self.rates.items()},
            }

    def config_overrides(self, config=None) -> list[str]:
        """The learned values as ``key=value`` overrides for :func:`~saltorch.config.load_config` (and so for
        the plain tracker). With a learned map configured, its weight goes to ``fusion.learned.weight``.
        Values are clipped into the config's allowed ranges (the bounds of ``config``'s fields, this twin's
        config when None) so the overrides always load."""
        config = self.config if config is None else config
        values = self.learned_values()
        weights = values["fusion.weights"]
        names = len(config.fusion.weights)
        if len(weights) == names + 1:
            values["fusion.weights"], values["fusion.learned.weight"] = weights[:names], weights[names]
        lines = []
        for key, value in values.items():
            low, high = field_bounds(config, key)
            if isinstance(value, list):
                text = "[" + ", ".join(repr(clip_to_bounds(v, low, high)) for v in value) + "]"
            else:
                text = repr(clip_to_bounds(value, low, high))
            lines.append(f"{key}={text}")
        return lines

    # -- one clip ----------------------------------------------------------------------------------------
    def frame_tables(self, frames: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """The look-up tables that depend on the frames ``(T, 3, H, W)`` alone: the edge integral image and
        the colour integral histograms (:class:`ClipInputs`). No parameter enters them, so a training loop
        builds them once per clip and passes them to every :meth:`forward` (``tables=``)."""
        if frames.dim() != 4 or frames.shape[1] != 3:
            raise ValueError(f"frames: expected (T, 3, H, W) RGB, got {tuple(frames.shape)}")
        settings = self.likelihood
        edge_integral = integral_image(edge_map(frames, settings.edges))
        chunks = [
            color_integral_histogram(chunk, settings.histogram_bins, settings.histogram_stride,
                                     soft=settings.soft_histograms)
            for chunk in frames.split(_HISTOGRAM_CHUNK)
        ]
        return edge_integral, torch.cat(chunks).contiguous(memory_format=torch.channels_last)

    def map_tables(self, maps: torch.Tensor) -> torch.Tensor:
        """What the integral image of the squared fused map of ``maps`` ``(T, K, H, W)`` is made of, ``(T, P,
        H + 1, W + 1)`` float64 with ``P = K (K + 1) / 2 + K + 1``
        (:func:`~saltorch.tracking.likelihood.fused_square_integrals`): with them (``map_tables=`` of :meth:`forward`)
        eq. 12 reads F^2's integral as their sum with coefficients of the fusion weights, so a training step
        builds no integral image of its own and its backward reaches the weights through ``P`` coefficients a
        frame instead of a whole image. No parameter enters them (maps without grad: a learned map being
        trained needs the plain path), so a training loop builds them once per clip."""
        if maps.dim() != 4 or maps.shape[1] != self.fusion_logits.numel():
            raise ValueError(
                f"maps: expected (T, K={self.fusion_logits.numel()}, H, W), one map per fusion weight, "
                f"got {tuple(maps.shape)}"
            )
        with torch.no_grad():
            return fused_square_integrals(maps)

    def prepare(
        self, maps: torch.Tensor, frames: torch.Tensor, tables: tuple[torch.Tensor, torch.Tensor] | None = None,
        map_tables: torch.Tensor | None = None,
    ) -> ClipInputs:
        """The per-frame look-up tables of a clip: maps ``(T, K, H, W)`` fused with :attr:`fusion_weights`
        (in the graph), edges and colour histograms of frames ``(T, 3, H, W)`` (``tables``: those of
        :meth:`frame_tables`, already built; ``map_tables``: :meth:`map_tables` of ``maps``, already built)."""
        if maps.dim() != 4 or maps.shape[1] != self.fusion_logits.numel():
            raise ValueError(
                f"maps: expected (T, K={self.fusion_logits.numel()}, H, W), one map per fusion weight, "
                f"got {tuple(maps.shape)}"
            )
        if frames.dim() != 4 or frames.shape[1] != 3 or frames.shape[0] != maps.shape[0] or frames.shape[-2:] != maps.shape[-2:]:
            want = (maps.shape[0], 3, *maps.shape[-2:])
            raise ValueError(f"frames: expected {want} like the maps, got {tuple(frames.shape)}")
        object_weights = None
        if map_tables is None:
            fused = fuse_maps(maps, self.fusion_weights.to(maps.dtype))
            object_integral = integral_image(fused * fused)
        else:
            count = maps.shape[1]
            want = (maps.shape[0], count * (count + 1) // 2 + count + 1, maps.shape[-2] + 1, maps.shape[-1] + 1)
            if tuple(map_tables.shape) != want:
                raise ValueError(f"map_tables: expected the map_tables of these maps, {want}, got "
                                 f"{tuple(map_tables.shape)}")
            if maps.requires_grad:
                raise ValueError("map_tables: the maps need a gradient (a learned map in training), which the "
                                 "tables built without one cannot pass on: leave map_tables out")
            object_integral = map_tables
            object_weights = fused_square_coefficients(maps, self.fusion_weights).to(map_tables.dtype)
        edge_integral, histogram_integral = self.frame_tables(frames) if tables is None else tables
        if edge_integral.shape[-2:] != object_integral.shape[-2:] or histogram_integral.shape[0] != maps.shape[0]:
            raise ValueError(
                f"tables: expected the frame_tables of these frames, got edges {tuple(edge_integral.shape)} for "
                f"maps {tuple(maps.shape)}"
            )
        return ClipInputs(object_integral, edge_integral, histogram_integral, object_weights)

    def initial_state(self, inputs: ClipInputs, start_box: torch.Tensor, walk: torch.Tensor) -> FilterState:
        """The filter on frame 0: every particle at ``start_box`` ``(4,)`` spread by one walk ``(1, N, 4)``
        (:func:`~saltorch.tracking.filter.start_particles`, as the plain filter starts), uniform weights, the start
        box's histogram."""
        integral = inputs.object_integral
        frame_size = (integral.shape[-2] - 1, integral.shape[-1] - 1)
        start_box = start_box.to(device=integral.device, dtype=torch.float64).view(1, 4)
        particles, weights = start_particles(start_box, self.num_particles, self.motion_noise, frame_size,
                                             self.min_size, draws=walk.to(start_box))
        stride = self.likelihood.histogram_stride
        histogram = box_histograms(inputs.histogram_integral[:1], start_box.view(1, 1, 4), stride)[:, 0]
        return FilterState(particles, weights, start_box, histogram)

    def filter_step(
        self,
        state: FilterState,
        object_integral: torch.Tensor,
        edge_integral: torch.Tensor,
        histogram_integral: torch.Tensor,
        walk: torch.Tensor,
        offset: torch.Tensor,
        generator: torch.Generator | None = None,
        object_weights: torch.Tensor | None = None,
        template: TemplateResponse | None = None,
    ) -> tuple[FilterState, torch.Tensor]:
        """One frame: the integral images of frame t (``(1, C, H + 1, W + 1)`` each), its walk draws
        ``(1, N, 4)`` and resampling offset ``(1, 1)`` -> the new state and the estimate ``(1, 4)``
        (``object_weights``: those of :class:`ClipInputs`, with the map tables as the object integral;
        ``template``: the object's correlation-filter response on the frame, a term with the template gain).

        The particles are scored by :func:`~saltorch.tracking.likelihood.particle_log_likelihood`, the plain
        tracker's score, with the learned gains. With systematic resampling (``tracker.resample``) a pure
        tensor function (no host synchronisation, no random state): what ``torch.compile`` captures; another
        resampler draws from ``generator``.
        """
        tables = ScoreTables(object_integral, edge_integral, histogram_integral, template, object_weights)
        frame_size = (object_integral.shape[-2] - 1, object_integral.shape[-1] - 1)
        gains = self.gains

        def score(particles: torch.Tensor) -> torch.Tensor:
            return particle_log_likelihood(tables, particles, self.likelihood, state.previous_box,
                                           state.previous_histogram, gains)

        systematic = self.resampler is systematic_resample
        particles, weights, box = differentiable_step(
            state.particles,
            state.weights,
            score,
            self.motion_noise,
            frame_size,
            alpha=self.alpha,
            min_size=self.min_size,
            generator=generator,
            walk_draws=walk.to(state.particles),
            resample_offset=offset.to(state.weights) if systematic else None,
            estimator=self.estimator,
            resampler=None if systematic else self.resampler,
        )
        stride = self.likelihood.histogram_stride
        histogram = box_histograms(histogram_integral, box.unsqueeze(1), stride)[:, 0]
        return FilterState(particles, weights, box, histogram), box

    def forward(
        self,
        maps: torch.Tensor,
        frames: torch.Tensor,
        start_box: torch.Tensor,
        generator: torch.Generator | None = None,
        draws: NoiseDraws | None = None,
        tables: tuple[torch.Tensor, torch.Tensor] | None = None,
        map_tables: torch.Tensor | None = None,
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
            map_tables: :meth:`map_tables` of ``maps``, when already built (maps without grad).
        """
        start_box = torch.as_tensor(start_box, dtype=torch.float64)
        if start_box.shape != (4,) or not torch.isfinite(start_box).all() or (start_box[2:] <= 0).any():
            raise ValueError(f"start_box: expected (4,) finite x, y, w, h with positive size, got {start_box.tolist()}")
        inputs = self.prepare(maps, frames, tables, map_tables)
        frames_count = maps.shape[0]
        if draws is None:
            draws = draw_noise(frames_count, self.num_particles, generator, maps.device, self.config.tracker.walk_draws)
        if draws.walk.shape != (frames_count, 1, self.num_particles, 4) or draws.offsets.shape != (frames_count, 1, 1):
            raise ValueError(
                f"draws: expected walk (T={frames_count}, 1, N={self.num_particles}, 4) and offsets (T, 1, 1), "
                f"got {tuple(draws.walk.shape)} and {tuple(draws.offsets.shape)}"
            )
        walk, offsets = draws.walk.to(maps.device), draws.offsets.to(maps.device)
        state = self.initial_state(inputs, start_box, walk[0])
        if self.target_aware:
            return self._track_with_models(inputs, maps, frames, state, walk, offsets, generator)
        step = self.filter_step if self._compiled_step is None else self._compiled_step
        # one split, not T slices: a slice's backward writes a zero tensor of the whole clip's integral
        object_integrals = inputs.object_integral.split(1)
        edge_integrals, histogram_integrals = inputs.edge_integral.split(1), inputs.histogram_integral.split(1)
        object_weights = [None] * frames_count if inputs.object_weights is None else inputs.object_weights.split(1)
        boxes = [state.previous_box]
        for t in range(1, frames_count):
            state, box = step(state, object_integrals[t], edge_integrals[t], histogram_integrals[t], walk[t],
                              offsets[t], generator, object_weights[t])
            boxes.append(box)
        return torch.cat(boxes)

    def _track_with_models(self, inputs: ClipInputs, maps: torch.Tensor, frames: torch.Tensor, state: FilterState,
                           walk: torch.Tensor, offsets: torch.Tensor, generator) -> torch.Tensor:
        """:meth:`forward` with the target-aware terms, in the order of the plain tracker's
        :meth:`~saltorch.tracking.attention.ObjectAttention.follow`: the template's response at the last estimate, the
        filter step scored on the mixed map with it, the confidence, the scale step, then the models' updates
        and eq. 14's reference (eager only)."""
        config = self.config
        target = config.fusion.target
        frame_size = tuple(frames.shape[-2:])
        start = clamp_boxes(state.previous_box, frame_size, self.min_size)[0]
        quantized = quantize_field(frames, target.bins) if self.mix > 0 else None
        fused = None
        if 0 < self.mix < 1:
            fused = fuse_maps(maps, self.fusion_weights.to(maps.dtype))
        table = None
        if self.mix > 0:
            table = self._colour_table(frames[:1], start, quantized[:1])
        template, model, translation = None, None, None
        if self.uses_template:
            template = CorrelationTemplate(config.template)
            template.fit(frames[:1], start.to(frames.dtype))
            model = (template.numerator, template.denominator)
            if config.template.translation_frames == "every":  # LCT's translation filter, learnt on every frame
                translation = model
        unlearnt = 0  # the confident frames since the filter last learnt
        rates, gains = self.rates, self.gains
        stride = self.likelihood.histogram_stride
        object_integrals = inputs.object_integral.split(1)
        edge_integrals, histogram_integrals = inputs.edge_integral.split(1), inputs.histogram_integral.split(1)
        object_weights = [None] * len(frames) if inputs.object_weights is None else inputs.object_weights.split(1)
        boxes = [state.previous_box]
        for t in range(1, len(frames)):
            frame = frames[t : t + 1]
            object_integral, weights = object_integrals[t], object_weights[t]
            if table is not None:  # the target map: alone (mix 1) or mixed into F
                probability = target_probability_map(frame, table, target.bins, quantized[t : t + 1]).to(torch.float64)
                mixed = probability if fused is None else (1 - self.target_mix) * fused[t : t + 1] + self.target_mix * probability
                object_integral, weights = integral_image(mixed * mixed), None
            elif fused is not None:  # no colour model yet (a box with no surround): the paper's F
                object_integral, weights = integral_image(fused[t : t + 1] ** 2), None
            reference, response, judged = state.previous_histogram, None, None
            if template is not None:
                # the particle score reads the translation filter where there is one, LMCF's test the filter of
                # the confident frames, both on the one window's spectrum
                response = template.respond(frame, state.previous_box[0], model, translation)
                judged = (response.map if response.judged is None else response.judged).to(torch.float64)
                response = TemplateResponse(response.map.to(torch.float64), response.origin, response.step)
            state, box = self.filter_step(state, object_integral, edge_integrals[t], histogram_integrals[t], walk[t],
                                          offsets[t], generator, weights, response if "template" in gains else None)
            confident = True
            if self.by_template:
                confident = template.judge(TemplateResponse(judged.detach(), response.origin, response.step))
            particles = state.particles
            if template is not None and template.searches_size(confident):
                factor, _ = template.search_scale(frame, box[0].detach().to(frame.dtype),
                                                  (model[0].detach(), model[1].detach()))
                if factor != 1.0:
                    particles = clamp_boxes(resize_boxes(particles, factor), frame_size, self.min_size)
                    box = clamp_boxes(resize_boxes(box, factor), frame_size, self.min_size)
            histogram = reference  # kept where this frame teaches nothing
            frame_filter = None  # the filter learnt on this frame, where a model learns from it
            learns = False  # whether the filter learns on this frame (ECO's sparse update: every k-th confident one)
            if template is not None and confident:
                unlearnt += 1
                learns = unlearnt >= config.template.update_every
            if template is not None and (learns or translation is not None):
                frame_filter = template.learnt(frame, box[0])
            if confident:
                if self.mix > 0:
                    learnt = self._colour_table(frame, box[0], quantized[t : t + 1])
                    if table is None:
                        table = learnt
                    elif learnt is not None:
                        rate = rates["fusion.target.update"]
                        table = (1 - rate) * table + rate * learnt
                if learns:
                    model = self._blended(model, frame_filter, unlearnt)
                    unlearnt = 0
                if self.reference != "first":
                    histogram = box_histograms(histogram_integrals[t], box.unsqueeze(1), stride)[:, 0]
                    if self.reference == "running":
                        rate = rates["likelihood.reference_rate"]
                        histogram = (1 - rate) * reference + rate * histogram
            if translation is not None:  # it learns on the doubted frames too, at the one filter's rate
                translation = self._blended(translation, frame_filter)
            state = FilterState(particles, state.weights, box, histogram)
            boxes.append(box)
        return torch.cat(boxes)

    def _blended(self, model: tuple[torch.Tensor, torch.Tensor], learnt: tuple[torch.Tensor, torch.Tensor],
                 frames: int = 1) -> tuple[torch.Tensor, torch.Tensor]:
        """``model`` ``(numerator, denominator)`` with a frame's ``learnt`` filter (:meth:`~saltorch.tracking.
        template.CorrelationTemplate.learnt`) blended in at ``template.update`` (its :func:`~saltorch.tracking.
        template.sparse_rate` for ``frames`` frames): the plain filter's running mean, differentiable in the rate
        and the box."""
        numerator, denominator = learnt
        rate = sparse_rate(self.rates["template.update"].to(numerator.real.dtype), frames)
        return (1 - rate) * model[0] + rate * numerator, (1 - rate) * model[1] + rate * denominator

    def _colour_table(self, frame: torch.Tensor, box: torch.Tensor, quantized: torch.Tensor) -> torch.Tensor | None:
        """DAT's ``P(object | colour)`` table ``(1, bins ** 3)`` float64 of ``box`` on ``frame`` (None: the box
        has no surround, so it says nothing)."""
        target = self.config.fusion.target
        table, has_surround = object_surround_likelihood(frame, box.detach().reshape(1, 4).to(frame), target.bins,
                                                         target.surround, quantized)
        return table.to(torch.float64) if bool(has_surround.all()) else None

    # -- the tracker protocol ------------------------------------------------------------------------------
    def _frame_inputs(self, frame: torch.Tensor) -> ClipInputs:
        """One frame's look-up tables ``(1, ...)`` with the current parameters (no grad)."""
        if self._stream is None or "saliency" not in self._stream:
            raise StartBoxRequired("LearnableTracker.step called before init")
        frame = frame.reshape(1, *frame.shape[-3:]).to(self.fusion_logits.device, torch.float32)
        maps = self._stream["saliency"].feature_maps(frame).to(torch.float64)
        return self.prepare(maps, frame.to(torch.float64))

    @torch.no_grad()
    def init(self, frame: torch.Tensor, box: torch.Tensor | None = None) -> TrackStep:
        """Start on ``frame`` ``(3, H, W)`` from ``box`` ``(4,)`` (the twin does not detect: a box is
        required); the random draws restart from the config's seed, in the plain filter's order."""
        if box is None:
            raise StartBoxRequired("LearnableTracker: init needs a start box (it tracks from a given box)")
        if self.target_aware:
            raise ValueError("LearnableTracker: frame by frame (init / step) the twin has the paper's terms only; "
                             "a config with target-aware terms is tracked by forward over the whole clip")
        device = self.fusion_logits.device
        saliency = StaticSaliency.from_config(self.config).to(device)
        generator = torch.Generator(device=device).manual_seed(self.config.seed)
        draws = WALK_DRAWS[self.config.tracker.walk_draws](generator)
        self._stream = {"saliency": saliency, "generator": generator, "draws": draws}
        inputs = self._frame_inputs(frame)
        walk = draws((1, self.num_particles, 4), device, torch.float32)
        start = torch.as_tensor(box, dtype=torch.float64).reshape(4)
        self._stream["state"] = self.initial_state(inputs, start, walk)
        return self._track_step(self._stream["state"].previous_box, inputs, "establishing")

    @torch.no_grad()
    def step(self, frame: torch.Tensor) -> TrackStep:
        """Track one more frame ``(3, H, W)``."""
        inputs = self._frame_inputs(frame)
        generator, device = self._stream["generator"], self.fusion_logits.device
        offset = torch.rand(1, 1, generator=generator, device=device)
        walk = self._stream["draws"]((1, self.num_particles, 4), device, torch.float32)
        state, box = self.filter_step(self._stream["state"], inputs.object_integral, inputs.edge_integral,
                                      inputs.histogram_integral, walk, offset, generator)
        self._stream["state"] = state
        return self._track_step(box, inputs, "following")

    def run(self, clip, init_box: torch.Tensor | None = None, progress=None) -> TrackResult:
        """Track a whole clip (the protocol's loop) from ``init_box`` or the clip's first true box."""
        if init_box is None:
            if clip.groundtruth is None or not torch.isfinite(clip.groundtruth[0]).all():
                raise StartBoxRequired(f"LearnableTracker: {clip.name} has no ground-truth box on frame 1 to start from")
            init_box = clip.start_box(self.config.data.start_shift)
        return super().run(clip, init_box, progress)

    @staticmethod
    def _track_step(box: torch.Tensor, inputs: ClipInputs, phase: str) -> TrackStep:
        score = object_description(inputs.object_integral, box.view(1, 1, 4), weights=inputs.object_weights)[0, 0].item()
        return TrackStep(box.reshape(4).float().cpu(), score, phase)


def clip_to_bounds(value: float, low: float | None, high: float | None) -> float:
    """``value`` clipped into ``[low, high]`` (a None bound: no limit on that side)."""
    return min(max(value, low if low is not None else value), high if high is not None else value)


def field_bounds(config, key: str) -> tuple[float | None, float | None]:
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
    error in pixels (``"center"``), continuous boxes (:func:`saltorch.boxes.iou`,
    :func:`~saltorch.boxes.center_error`).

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

