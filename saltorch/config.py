"""Typed configuration: YAML in, dotted ``key.sub=value`` overrides, errors that name the bad key.

Every value the method leaves open is a field here, so an ablation can flip it. A field's type hint says
what it accepts (``int``, ``float``, ``bool``, ``str``, ``Literal[...]``, ``list[float]``, ``X | None``);
``field(metadata={"min": ..., "max": ...})`` bounds a number; a name that picks a function or class is
checked against its registry (``_choice(default, "module:REGISTRY")``: the registry is the one list of such
names, read when a config is loaded, so this module imports no stage). Loading checks every key against the
dataclasses and stops at the first problem with a :class:`~saltorch.errors.ConfigError` such as::

    configs/default.yaml: tracker.particles: got -3, allowed: an integer >= 1

The configs that ship with saltorch are package data (``saltorch/configs/``), so a name works from any
directory and any install: ``load_config("target_aware")``, ``python -m saltorch.run target_aware``. The names
(:func:`named_configs`) are the files' paths below that folder without ``.yaml``, e.g. ``default``,
``target_aware``, ``ablations/target_aware_hog``; a path to a YAML file works as well.
"""

from __future__ import annotations

import dataclasses
import functools
import importlib
import inspect
import io
import types
import typing
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import yaml

from saltorch.data.synthetic import SCENARIOS
from saltorch.errors import ConfigError


__all__ = [
    "AttentionConfig",
    "CenterSurroundConfig",
    "Config",
    "ContrastConfig",
    "DataConfig",
    "DetectionConfig",
    "DistributionConfig",
    "FeaturesConfig",
    "FlowConfig",
    "FusionConfig",
    "GmmDistributionConfig",
    "LearnedMapConfig",
    "LikelihoodConfig",
    "MotionContrastConfig",
    "MotionDistributionConfig",
    "MotionFeaturesConfig",
    "MotionHistogramConfig",
    "OutputConfig",
    "SegmentationDistributionConfig",
    "SyntheticConfig",
    "TargetConfig",
    "TemplateConfig",
    "TrackerConfig",
    "check_section",
    "CONFIGS",
    "config_path",
    "config_to_dict",
    "dump_config",
    "load_config",
    "named_configs",
    "overrides_tree",
    "parse_override",
    "registry_names",
    "section_arguments",
]

def _bounded(default: Any, minimum: float | None = None, maximum: float | None = None, odd: bool = False,
             **kwargs: Any) -> Any:
    metadata = {"min": minimum, "max": maximum, "odd": odd}
    if isinstance(default, list):
        return field(default_factory=lambda: list(default), metadata=metadata, **kwargs)
    return field(default=default, metadata=metadata, **kwargs)


def _choice(default: Any, registry: str) -> Any:
    """A field whose value (or each list item) is a key of the registry ``"module:NAME"``."""
    if isinstance(default, list):
        return field(default_factory=lambda: list(default), metadata={"registry": registry})
    return field(default=default, metadata={"registry": registry})


@functools.cache
def registry_names(registry: str) -> tuple[str, ...]:
    """The names of a registry ``"module:NAME"`` (a dict or tuple of names), e.g.
    ``registry_names("saltorch.tracking.filter:RESAMPLERS")``."""
    module, name = registry.split(":")
    return tuple(getattr(importlib.import_module(module), name))


@dataclass
class SyntheticConfig:
    """The built-in procedurally rendered clip, used when ``data.path`` is empty."""

    scenario: Literal[SCENARIOS] = "moving_object"  # one of saltorch.data.synthetic.SCENARIOS
    frames: int | None = _bounded(None, 2, 100_000)  # None: the scenario's own length (SCENARIO_FRAMES, else 60)
    height: int = _bounded(240, 32, 4096)
    width: int = _bounded(320, 32, 4096)


@dataclass
class DataConfig:
    path: str = ""  # a clip folder, a video file or an image glob; empty: the built-in synthetic clip
    groundtruth: str = ""  # ground truth for a video or a glob (a folder finds its own)
    max_side: int | None = _bounded(320, 16, 8192)  # frames larger than this are shrunk, boxes scaled
    max_frames: int | None = _bounded(None, 1, 10_000_000)  # track only the first frames; None: all
    # a frame that does not decode (or has another size) mid-clip: stop with its name, skip it (not tracked,
    # its row repeats the last box) or hold (the last good frame is tracked again); marked in track.csv
    on_bad_frame: Literal["stop", "skip", "hold"] = "stop"
    # px of the original frames added to the x and y of the first ground-truth box a track starts from
    # (tracker.init: groundtruth, every tracker of an evaluation): OTB's spatial robustness check, how much a
    # start that is not exactly the annotation changes a result (experiments/spread.py)
    start_shift: list[float] = _bounded([0.0, 0.0], -10_000.0, 10_000.0)
    synthetic: SyntheticConfig = field(default_factory=SyntheticConfig)


@dataclass
class ContrastConfig:
    """Multi-scale contrast (eq. 4)."""

    levels: int = _bounded(6, 1, 12)  # Gaussian pyramid levels, the original included ([Liu07]: 6)
    # square neighbourhood side: 3 is the paper's 8-neighbourhood, 9 [Liu07]'s window, the better fused map on
    # ECSSD with Lab (docs/settings.md)
    window: int = _bounded(9, 3, 31, odd=True)
    color_space: Literal["rgb", "lab"] = "lab"
    # long side the image is shrunk to first (None: full size): a quarter of the cost, the same max F on ECSSD
    working_side: int | None = _bounded(160, 16, 8192)


@dataclass
class CenterSurroundConfig:
    """Center-surround histogram (eq. 5), computed on integral histograms at a reduced resolution."""

    color_space: Literal["rgb", "lab"] = "lab"  # Lab: a better max F on ECSSD than RGB (docs/settings.md)
    bins: int = _bounded(4, 2, 16)  # per channel
    mode: Literal["joint", "per_channel"] = "joint"  # joint: bins ** 3 colour bins
    # long side the field is resized to (None: full size): 80 is where a larger side stops paying for its cost
    # in fused max F on ECSSD (docs/settings.md)
    working_side: int | None = _bounded(80, 8, 4096)
    stride: int = _bounded(2, 1, 64)  # grid step of the rectangle centres, working pixels
    sizes: list[float] = _bounded([0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7], 0.01, 1.0)  # of min(H, W) ([Liu07])
    aspect_ratios: list[float] = _bounded([0.5, 0.75, 1.0, 1.5, 2.0], 0.1, 10.0)


@dataclass
class SegmentationDistributionConfig:
    """Colour spatial distribution on a Felzenszwalb-Huttenlocher segmentation (eq. 6, the paper's)."""

    sigma: float = _bounded(0.5, 0.0, 10.0)  # Gaussian smoothing before segmenting
    k: float = _bounded(300.0, 1.0, 1e6)  # the segmenter's scale: larger k, larger segments
    min_size: int = _bounded(100, 1, 1_000_000)  # smallest segment, pixels at working_side
    per_channel: bool = True  # segment R, G, B apart and merge (the paper); false: the colour image at once
    palette_levels: int = _bounded(8, 2, 256)  # quantisation of segment mean colours into indexed colours
    working_side: int | None = _bounded(96, 16, 4096)  # long side segmented; None: full size
    spread: Literal["mean", "sum"] = "mean"  # mean absolute deviation per colour, or the printed sum
    score: Literal["complement", "inverse"] = "complement"  # 1 - normalised spread, or 1 / spread
    center_weighting: bool = True  # times (1 - D(c)), the distance to the centre ([Liu07])


@dataclass
class GmmDistributionConfig:
    """Colour spatial distribution on a Gaussian mixture ([Liu07]); differentiable."""

    color_space: Literal["rgb", "lab"] = "lab"
    components: int = _bounded(8, 1, 64)
    iterations: int = _bounded(10, 0, 1000)  # EM iterations
    working_side: int | None = _bounded(64, 8, 4096)
    center_weighting: bool = True


@dataclass
class DistributionConfig:
    """The global feature. ``method`` is what the feature name ``distribution`` in fusion.features means."""

    method: Literal["segmentation", "gmm"] = "segmentation"
    segmentation: SegmentationDistributionConfig = field(default_factory=SegmentationDistributionConfig)
    gmm: GmmDistributionConfig = field(default_factory=GmmDistributionConfig)


@dataclass
class MotionContrastConfig:
    """Multi-scale motion contrast (eq. 7): eq. 4 on the dense motion field."""

    levels: int = _bounded(6, 1, 12)
    window: int = _bounded(3, 3, 31, odd=True)
    working_side: int | None = _bounded(160, 16, 4096)  # the field is smooth: half size costs nothing


@dataclass
class MotionHistogramConfig:
    """Center-surround histogram of motion vectors (eq. 8): eq. 5 on the field."""

    range: float = _bounded(6.0, 0.5, 1000.0)  # displacements binned over (-range, range) pixels per axis
    bins: int = _bounded(7, 2, 64)  # odd: zero motion in the middle of a bin, not on an edge
    mode: Literal["joint", "per_channel"] = "joint"
    working_side: int | None = _bounded(64, 8, 4096)
    stride: int = _bounded(2, 1, 64)
    sizes: list[float] = _bounded([0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7], 0.01, 1.0)  # as the static feature's
    aspect_ratios: list[float] = _bounded([0.5, 0.75, 1.0, 1.5, 2.0], 0.1, 10.0)


@dataclass
class MotionDistributionConfig:
    """GMM motion spatial distribution (eq. 9)."""

    components: int = _bounded(5, 1, 64)
    iterations: int = _bounded(5, 0, 1000)
    working_side: int | None = _bounded(64, 8, 4096)
    center_weighting: bool = False  # eq. 9 has no centre term


@dataclass
class MotionFeaturesConfig:
    min_relative_motion: float = _bounded(0.5, 0.0, 1000.0)  # px: a field moving less against its mean is still
    contrast: MotionContrastConfig = field(default_factory=MotionContrastConfig)
    center_surround: MotionHistogramConfig = field(default_factory=MotionHistogramConfig)
    distribution: MotionDistributionConfig = field(default_factory=MotionDistributionConfig)


@dataclass
class FeaturesConfig:
    contrast: ContrastConfig = field(default_factory=ContrastConfig)
    center_surround: CenterSurroundConfig = field(default_factory=CenterSurroundConfig)
    distribution: DistributionConfig = field(default_factory=DistributionConfig)
    motion: MotionFeaturesConfig = field(default_factory=MotionFeaturesConfig)


@dataclass
class FlowConfig:
    """The motion field (section 2): pyramidal Lucas-Kanade on sparse points, splatted into a dense field."""

    backend: Literal["torch", "opencv"] = "opencv"  # opencv: the faster on the CPU (docs/speed.md)
    points: Literal["shi_tomasi", "grid"] = "shi_tomasi"
    max_points: int = _bounded(500, 1, 100_000)  # Shi-Tomasi corners per frame
    spacing: float = _bounded(8.0, 1.0, 1000.0)  # grid spacing, pixels
    margin: int = _bounded(10, 0, 1000)  # least distance of a point to the border, pixels
    win_size: int = _bounded(21, 3, 101)  # Lucas-Kanade window side (OpenCV's default)
    levels: int = _bounded(3, 0, 10)  # pyramid levels above the original (OpenCV's maxLevel)
    sigma: float = _bounded(2.5, 0.5, 1000.0)  # "lighting": Gaussian spot std of each point's displacement, px
    min_weight: float = _bounded(0.1, 0.0, 100.0)  # splat weight under which the field is 0 (no point near)


@dataclass
class LearnedMapConfig:
    """A learned saliency map that joins the static fusion as one more feature
    (saltorch.saliency.fusion.load_learned_map).

    ``module`` is an import path ``"package.module:Class"`` of an ``nn.Module`` built with no arguments whose
    ``forward`` maps frames ``(B, 3, H, W)`` RGB in [0, 1] to ``(B, 1, H, W)`` in [0, 1]; ``checkpoint`` a
    ``state_dict`` saved with ``torch.save``: a file path, or ``"package:path"`` for one shipped in a package
    (``"saltorch:checkpoints/tiny_saliency_ecssd.pt"``, the ECSSD-trained
    :class:`~saltorch.saliency.models.TinySaliencyNet`). The map comes after ``fusion.features`` and its ``weight``
    after ``fusion.weights``; the whole list is renormalised to sum 1 when fused. ``module: null``: no learned map.
    It joins the static set only: a frame that selects the motion set (``fusion.selection``) is fused without
    it, and the tracker says so in its log when ``fusion.selection`` is not ``static``.
    """

    module: str | None = None
    checkpoint: str | None = None
    weight: float = _bounded(0.25, 0.0, 1e6)
    name: str = "learned"


@dataclass
class TargetConfig:
    """A target-specific (top-down) saliency map mixed into F, beyond the paper (saltorch.tracking.target): each pixel's
    ``P(object | colour)`` from the object's box against its surround (DAT, Possegger et al. 2015), learnt on
    the first box and blended with each confident estimate's. ``mix: 0`` is the paper's F (the map is not
    built); 1 replaces F by the target map; in between, ``(1 - mix) F + mix P``. The defaults are DAT's
    published ones (16 bins per channel, the surround 1.9 times the box, model update 0.05), but for its
    distractor-aware part, off by default."""

    mix: float = _bounded(0.0, 0.0, 1.0)
    bins: int = _bounded(16, 2, 32)
    surround: float = _bounded(1.9, 1.05, 10.0)
    update: float = _bounded(0.05, 0.0, 1.0)
    # DAT's distractor-aware part: look-alikes (windows of the box's size in the search region, box plus
    # search_padding x its longer side, holding at least distractor_ratio of the box's mean P) teach a second
    # model, object against them, and the map is the mean of the two (DAT: on, 0.5, 2)
    distractors: bool = False
    distractor_ratio: float = _bounded(0.5, 0.0, 1.0)
    search_padding: float = _bounded(2.0, 0.0, 10.0)


@dataclass
class FusionConfig:
    """Which feature maps make the fused map F (eq. 10) and how they are weighted.

    The fixed ``weights`` / ``motion_weights`` (the paper: local / regional / global = 0.3 / 0.45 / 0.25) serve
    the detection (they are also the CRF's lambda_k) and ``weighting: fixed``; ``saliency_ratio`` weighs each
    map by its saliency inside the previous box enlarged by ``enlarge`` against outside (eq. 11).
    ``selection`` picks the static or the motion set per frame from the frame difference over the border band
    (``band``, a fraction of the short side) and over the whole image, Gaussian-smoothed by ``smoothing`` px.
    """

    features: list[str] = _choice(
        ["contrast", "center_surround", "distribution"], "saltorch.saliency.fusion:STATIC_FEATURES"
    )
    weights: list[float] = _bounded([0.3, 0.45, 0.25], 0.0, 1e6)
    motion_features: list[str] = _choice(
        ["motion_contrast", "motion_center_surround", "motion_distribution"], "saltorch.saliency.fusion:MOTION_FEATURES"
    )
    motion_weights: list[float] = _bounded([0.3, 0.45, 0.25], 0.0, 1e6)
    weighting: Literal["saliency_ratio", "fixed"] = "saliency_ratio"
    enlarge: float = _bounded(1.5, 1.0, 10.0)
    selection: Literal["auto", "static", "motion", "both"] = "auto"
    band: float = _bounded(0.1, 0.01, 0.5)
    smoothing: float = _bounded(2.0, 0.1, 50.0)
    border_threshold: float = _bounded(0.003, 0.0, 1.0)  # mean |grey difference| in the band: still under it
    whole_threshold: float = _bounded(0.0001, 0.0, 1.0)  # over the whole image: moving above it
    learned: LearnedMapConfig = field(default_factory=LearnedMapConfig)  # a learned map as one more feature
    target: TargetConfig = field(default_factory=TargetConfig)  # beyond the paper: the target's colour map


@dataclass
class DetectionConfig:
    """Attention establishing (section 6): the CRF over the feature maps, then the box holding most of the
    salient pixels. The CRF's lambda_k are ``fusion.weights`` (the paper's manual 0.3 / 0.45 / 0.25 serve both).
    ``method: threshold`` thresholds the fused map instead (a baseline)."""

    method: Literal["crf", "threshold"] = "crf"
    # exact min-cut, or the differentiable mean field
    solver: str = _choice("min_cut", "saltorch.saliency.detection:SOLVERS")
    pairwise_weight: float = _bounded(1.0, 0.0, 1e6)  # scale of the contrast-sensitive smoothness term
    unit_peak: bool = True  # scale the maps so the weighted sum peaks at 1 (detection.scale_to_unit_peak)
    iterations: int = _bounded(10, 0, 1000)  # mean-field iterations
    temperature: float = _bounded(0.5, 1e-3, 100.0)  # mean-field temperature
    threshold: float | None = _bounded(None, 0.0, 1.0)  # method threshold: on the [0, 1] map; None: Otsu
    box_fraction: float = _bounded(0.95, 0.5, 1.0)  # [Liu07]: the smallest box with 95 % of them


@dataclass
class LikelihoodConfig:
    """How a particle is weighed (eqs. 3, 12-16): ``exponential``: ``exp(a F + b Sc - Tc)``; ``product``:
    ``F^a Sc^b exp(-Tc)`` (the paper's printed product with a = b = 1). ``Tc = beta1 ||X_t - X_{t-1}|| / size +
    beta2 chi2(h(X_t), h(X_{t-1}))``. A gain of 0 leaves its term out (and its integral image unbuilt)."""

    form: str = _choice("exponential", "saltorch.tracking.likelihood:PARTICLE_WEIGHTS")
    object_gain: float = _bounded(40.0, 0.0, 10_000.0)  # a: eq. 12, the saliency inside the box
    # beyond the paper: "contrast", eq. 12's mean inside minus the same over the ring of equal area around the
    # box (a score that does not reward shrinking onto a salient core); "mean" is eq. 12
    object_score: str = _choice("mean", "saltorch.tracking.likelihood:OBJECT_SCORES")
    # the coherence gains were picked on the first 150 frames of the real clips from the true first box
    # (docs/settings.md)
    spatial_gain: float = _bounded(10.0, 0.0, 10_000.0)  # b: eq. 13, the edges along the box border
    band: float = _bounded(2.0, 0.0, 1000.0)  # half-width of the border band (pixels, or a fraction of min(w, h))
    band_unit: str = _choice("pixels", "saltorch.tracking.likelihood:BAND_UNITS")
    edges: str = _choice("sobel", "saltorch.tracking.likelihood:EDGE_METHODS")
    displacement_gain: float = _bounded(5.0, 0.0, 10_000.0)  # beta1: eq. 14, the box's move relative to its size
    # beyond the paper: the frames the displacement is counted on, every one or only those the template doubts
    # (attention.confidence: template): on a confident frame the box moves as far as the walk and the evidence
    # take it, and a doubted one holds it near the last box
    displacement_frames: Literal["every", "doubted"] = "every"
    histogram_gain: float = _bounded(60.0, 0.0, 10_000.0)  # beta2: eq. 14, chi2 of the colour histograms
    histogram_bins: int = _bounded(4, 2, 16)  # per RGB channel, joint
    histogram_stride: int = _bounded(2, 1, 16)  # block side of the colour integral histogram, pixels
    soft_histograms: bool = False  # linear colour binning: the chi2 differentiable in the colours too
    inside_only: bool = False  # eq. 13's band only inside the box
    # eq. 14's move relative to the box size, or pixels
    displacement_scale: str = _choice("box", "saltorch.tracking.likelihood:DISPLACEMENT_SCALES")
    # eq. 14's colour reference: "last" (the paper: the last estimate's histogram, so drift becomes the
    # reference), "first" (the first box's), "running" (blended with each estimate's at reference_rate)
    reference: Literal["last", "first", "running"] = "last"
    reference_rate: float = _bounded(0.05, 0.0, 1.0)
    # beyond the paper: + template_gain R, the object's correlation-filter response at the particle's centre
    # (saltorch.tracking.template, the `template` section); 0 leaves it out
    template_gain: float = _bounded(0.0, 0.0, 10_000.0)


@dataclass
class TemplateConfig:
    """An object's correlation filter, beyond the paper (saltorch.tracking.template): a multi-channel DCF on the cells
    of the box's window (HOG-like, or Staple's fHOG: ``features``), learnt on the first box and updated from
    confident estimates. It is built when something uses it: its response as a particle-score term
    (``likelihood.template_gain``), its scale search (``scales > 1``) or its confidence (LMCF's peak and APCE
    test: ``attention.confidence: template``). The defaults are published ones: Staple's (Bertinetto et al.
    2016) window padding 1, area 150^2, 4-px cells, output sigma 1/16, lambda 1e-3, learning rate 0.01; DSST's
    scale step 1.02 (5 of its 33 scales, searched with the translation filter as SAMF does); LMCF's (Wang et
    al. 2017) confidence ratios."""

    # the cells' features: HOG-like unsigned histograms (hog), Staple's fHOG (signed and unsigned, 28 channels:
    # fhog), or fHOG beside the cells' Colour Names (39 channels: fhog_cn, as CSR-DCF and ECO-HC)
    features: str = _choice("hog", "saltorch.tracking.template:CELL_FEATURES")
    cell: int = _bounded(4, 1, 32)
    padding: float = _bounded(1.0, 0.0, 10.0)  # the window: the box grown by padding x its mean side
    area_side: int = _bounded(150, 16, 1024)  # the window resampled to this area (side^2 px)
    # the cell grid's sides rounded to the nearest 2^a 3^b 5^c instead of the nearest integer (Staple): such
    # sides FFT fast (a prime side such as 37 costs 3-6x what 36 does), as OpenCV's trackers use its
    # getOptimalDFTSize; a side of 30 to 50 cells (the usual) moves by 6 % at most
    smooth_grid: bool = False
    # how the windows' half spectra and the responses are made: fft (torch.fft), matrix (products with the
    # DFT's matrices, saltorch.tracking.spectra: the same values up to float rounding; on one CPU thread about
    # 4x faster on grids with a prime side, as the template's often are, and slower on smooth ones), or by_side
    # (each side by the FFT where its prime factors are at most 13, by the matrix where not: the FFT's values
    # bit for bit on a grid of two such sides, and as fast as the faster of the two elsewhere)
    transform: str = _choice("fft", "saltorch.tracking.spectra:TRANSFORMS")
    sigma: float = _bounded(1 / 16, 1e-3, 1.0)  # the label's sigma over the target's side
    regularization: float = _bounded(1e-3, 0.0, 1e6)
    update: float = _bounded(0.01, 0.0, 1.0)
    # ECO's sparse update (Danelljan et al. 2017, N_S = 6; ECO-HC's model rate 0.009 is Staple's 0.01): the
    # filter learns on every update_every-th frame it would learn on (a confident one), that frame blended in
    # at 1 - (1 - update)^k for the k such frames since the last update, so that the model's memory in frames
    # stays update's while it changes, and is learnt, k times less often; 1: on each of them (Staple)
    update_every: int = _bounded(1, 1, 1000)
    scales: int = _bounded(1, 1, 33)  # sizes searched per frame (1: no scale step)
    scale_step: float = _bounded(1.02, 1.0, 2.0)
    # how the sizes are searched: windows (the translation filter's peak over `scales` whole windows, as SAMF),
    # or dsst (DSST's own 1-D scale filter over `scales` sizes of the target, as CSRT: each size's fHOG at
    # scale_model_area px, a label of sigma scale_sigma x sqrt(scales), learnt at scale_rate with lambda
    # scale_regularization; DSST's 33 sizes, 512 px, 1/4, 0.025 and 0.01 from Danelljan et al. 2014)
    scale_search: Literal["windows", "dsst"] = "windows"
    scale_model_area: int = _bounded(512, 16, 65536)
    scale_sigma: float = _bounded(0.25, 1e-3, 10.0)
    scale_rate: float = _bounded(0.025, 0.0, 1.0)
    scale_regularization: float = _bounded(0.01, 0.0, 1e6)
    # the frames whose size is searched: the confident ones (a frame the template doubts keeps its size), or
    # every followed frame (LMCF gates only the models' updates; DSST and Staple search the size every frame)
    scale_frames: Literal["confident", "every"] = "confident"
    # SiamFC's (Bertinetto et al. 2016) scale search: the peaks of the windows other than the current size
    # count scale_penalty times theirs (a size changes only where a window answers clearly better, not on a
    # 2 % step's noise), and the size moves scale_damping of the way to the best window's (1, 1: SAMF's plain
    # argmax; SiamFC's 0.9745 and 0.59)
    scale_penalty: float = _bounded(1.0, 1e-3, 1.0)
    scale_damping: float = _bounded(1.0, 0.0, 1.0)
    # the size between the windows' steps, as fDSST interpolates its scale scores between the sampled scales
    # (Danelljan et al. 2017, with a trigonometric polynomial there): none (the best window's size), or
    # parabola (the vertex of the parabola through the best window's penalised peak and its two neighbours',
    # in steps), so that a sub-pixel change moves the size by part of a step, not a whole one
    scale_interpolation: Literal["none", "parabola"] = "none"
    # the window a confident frame's update learns from where the size found lies between the searched
    # windows' (scale_interpolation, scale_damping): found (one of that size, cropped, described and
    # transformed afresh), or nearest (the searched window nearest the size found, whose spectrum the search
    # made: the model learns on a window up to half a step off the box's size, and no window is made again)
    update_window: Literal["found", "nearest"] = "found"
    # LMCF's confidence (Wang et al. 2017): a frame is confident when the response's peak and APCE are at
    # least these fractions of their historical means; others change no model (an occlusion)
    peak_ratio: float = _bounded(0.7, 0.0, 10.0)
    apce_ratio: float = _bounded(0.45, 0.0, 10.0)
    # which frames the means are over (LMCF says "historical average" only): the confident ones, or every
    # tracked frame, so that a target whose appearance drifts past the frozen models' reach lowers the bar
    # and is judged confident (and learnt from) again, rather than never
    history: Literal["confident", "every"] = "confident"
    # how long the means remember: clip (every frame judged since the object's first, LMCF's historical
    # average), or model (the same until the frames judged outnumber the filter's memory, 1 / update, then
    # running means at its rate: the level of the frames the filter still remembers, so that a long clip's
    # early peaks do not keep a target whose look changed doubted, and unlearnt, for good)
    history_span: Literal["clip", "model"] = "clip"
    # particles that take the place of as many random-walk ones each frame, drawn about the filter's peak
    # (MCPF, Zhang et al. 2017, samples about the correlation peak): the first exactly there, the others moved
    # by proposal_spread x the box's sides (normal); 0: the random walk alone (eq. 15)
    proposals: int = _bounded(0, 0, 100_000)
    proposal_spread: float = _bounded(0.05, 0.0, 1.0)
    # MCPF's move (Zhang et al. 2017: the particles moved by the correlation filter toward its modes before
    # they are weighed): each walked particle shifted by whole cells to the response's highest cell within this
    # x the box's mean side of its own; 0: not moved
    mode_reach: float = _bounded(0.0, 0.0, 2.0)
    # CSR-DCF's constrained filter (Lukezic et al. 2017): each channel's filter learnt by ADMM with its spatial
    # support held to the window's reliable cells, so that what surrounds the target is not learnt as part of
    # it: none (the unconstrained DCF above), box (the box's cells: CSR-DCF without its segmentation), map
    # (the object's own map in the window, the target map where fusion.target.mix is 1, times CSR-DCF's
    # central prior, segmented by the CRF of section 6 on the cell grid, whose pairwise weight on the window's
    # pixels is reliability_smoothing (detection.pairwise_weight's 1); under 5 % of the box's cells: the box)
    reliability: Literal["none", "box", "map"] = "none"
    reliability_smoothing: float = _bounded(1.0, 0.0, 100.0)
    admm_iterations: int = _bounded(4, 0, 100)  # CSR-DCF's 4 (mu 5, x3 a step up to 20, lambda mu / 100)
    # CSR-DCF's channel reliability: each channel's response weighted by its filter's peak on the frames it
    # was learnt on (normalised to sum 1, updated at `update`); off: every channel 1 / channels
    channel_weights: bool = False
    # the frames the filter behind the particle score's template term learns on: the confident ones (the one
    # filter, which also judges, sizes and finds the lost target again), or every followed frame, LCT's
    # translation filter (Ma et al. 2015) beside the filter of the confident frames that keeps judging, sizing
    # and finding: a target whose look changes while the filter doubts it stays followed
    translation_frames: Literal["confident", "every"] = "confident"
    # CACF (Mueller et al. 2017, the context-aware correlation filter): the four windows one box height above
    # and below and one box width left and right of the target's learnt to answer 0, their energy weighted by
    # this in the filter's denominator, so that what stands beside the target is not followed (Staple-CA's 0.5
    # with Staple's denominator summed over the channels, as here); 0: no context (the DCF above)
    context_weight: float = _bounded(0.0, 0.0, 1e3)


@dataclass
class TrackerConfig:
    init: Literal["groundtruth", "saliency"] = "saliency"  # detection on frame 1 (section 6), or its true box
    objects: int = _bounded(1, 1, 64)  # K filters, each on its own object (the others' boxes suppressed)
    particles: int = _bounded(100, 1, 100_000)
    # random-walk std (eq. 15) of x, y, w, h, as fractions of the current box's sides (walk_scale)
    motion_noise: list[float] = _bounded([0.08, 0.08, 0.005, 0.005], 0.0, 1.0)
    # what the x / y deviations are fractions of: sides (each box's width and height), or mean_side (the
    # mean of the two in x and y alike, as the template's window grows; w / h stay fractions of their own)
    walk_scale: str = _choice("sides", "saltorch.tracking.filter:WALK_SCALES")
    # how the walk's normal draws are made: gaussian (Monte Carlo, from the seed's generator) or sobol (a scrambled
    # Sobol sequence through the normal's inverse CDF: randomised quasi-Monte Carlo, a cloud that varies less
    # with the seed)
    walk_draws: str = _choice("gaussian", "saltorch.tracking.filter:WALK_DRAWS")
    # beyond the paper: the x / y walk widened to speed_noise_gain times the recent speed (box sizes per frame,
    # a running mean), at most max_motion_noise; 0: the fixed walk of eq. 15
    speed_noise_gain: float = _bounded(0.0, 0.0, 100.0)
    max_motion_noise: float = _bounded(0.3, 0.0, 1.0)
    min_size: float = _bounded(4.0, 1.0, 4096.0)  # smallest box side, pixels
    resample: str = _choice("systematic", "saltorch.tracking.filter:RESAMPLERS")
    ess_fraction: float = _bounded(1.0, 0.0, 1.0)  # resample when ESS < fraction * N (1.0: every frame)
    estimate: str = _choice("mean", "saltorch.tracking.filter:ESTIMATORS")
    # beyond the paper: the particles' drift before the walk, random_walk (eq. 15: none) or constant_velocity
    # (by the estimate's last move, the second-order dynamics of Perez et al. 2002's colour particle filter)
    motion: str = _choice("random_walk", "saltorch.tracking.filter:MOTION_MODELS")
    batch_frames: int = _bounded(16, 1, 4096)  # frames whose saliency maps are computed in one batch (live too)


@dataclass
class AttentionConfig:
    """Attention shifting (PAPER.md section 7): when is the held object gone, and what then.

    An object is lost when its box leaves the frame (less than ``min_inside`` of it inside), when no particle
    encloses saliency anywhere near its running level (``drop_ratio`` of it: the weights have nothing to
    collapse onto), or when the estimate's F (eq. 12) stays under ``drop_ratio`` of the level for
    ``patience`` frames. The level is a running mean of F (``momentum``) over the frames it was held.
    ``shift: redetect`` then runs the detection on the frame (the held boxes of other objects suppressed) and
    restarts the filter there; ``filter`` spreads the particles over the frame and lets the weights carry the
    filter to the new most salient object; ``none`` never declares a loss.
    """

    shift: str = _choice("redetect", "saltorch.tracking.attention:SHIFT_POLICIES")
    drop_ratio: float = _bounded(0.35, 0.0, 1.0)
    patience: int = _bounded(5, 1, 1000)
    momentum: float = _bounded(0.9, 0.0, 1.0)
    min_inside: float = _bounded(0.5, 0.0, 1.0)
    # a re-detected box must hold this many times the frame's mean saliency (background alone: about 1.6)
    min_contrast: float = _bounded(2.0, 0.0, 1000.0)
    min_area: float = _bounded(0.005, 0.0, 1.0)  # and cover this fraction of the frame (not a fragment)
    settle_frames: int = _bounded(5, 0, 1000)  # after a shift, detections overlapping the box refine it
    # a scene cut (every object lost, re-detected): the frame difference over cut_ratio x its recent median
    # and over cut_min (real clips: at most 2.98 x and 0.14; splices of two clips: 0.13-0.36); 0: never
    cut_ratio: float = _bounded(4.0, 0.0, 1000.0)
    cut_min: float = _bounded(0.1, 0.0, 1.0)
    suppress_enlarge: float = _bounded(1.2, 1.0, 10.0)  # several objects: held boxes grown by this are zeroed
    # beyond the paper: "saliency" (the checks above on F) or "template" (the correlation filter's confidence,
    # template.peak_ratio / apce_ratio): no model learns on an unconfident frame, after patience of them the
    # target is searched for as itself (the filter still following), and a target that left the frame is
    # searched for search_frames frames before the shift policy moves attention to a new salient object
    confidence: Literal["saliency", "template"] = "saliency"
    search_frames: int = _bounded(150, 0, 100_000)
    # where that search looks for the known target with its template: "places", the strongest windows of its
    # target map (and where it was lost); "crf", there and at the box of the detection section's CRF with the
    # target map as its one unary (the target's colour segmented by the min-cut, its most salient component)
    redetect: Literal["places", "crf"] = "places"
    # beyond the paper: a place that search finds counts only within this many standard deviations of where the
    # target was lost or of where its filter, still following, is now: the deviation the filter's own walk
    # (tracker.motion_noise) spreads to over the frames since (the validation gate of Bar-Shalom and Fortmann;
    # 3.03 is the 99 % gate in 2-D); 0: anywhere
    reacquire_gate: float = _bounded(0.0, 0.0, 1000.0)
    # with a gate, where the strongest windows of the target map are chosen: "frame", over the whole frame (then
    # the gate keeps those inside it); "gate", among the windows whose centres the gate keeps
    reacquire_places: Literal["frame", "gate"] = "frame"
    # the search also tries the window of the box the filter follows, so that a place elsewhere re-acquires the
    # target only where the template answers it above that box (and the box itself, where it answers best and
    # passes LMCF's test, is held again where the peak is)
    search_followed: bool = False


@dataclass
class OutputConfig:
    dir: str = "results"
    name: str = ""  # the run folder under dir; empty: <config file stem>-<clip name>
    video: bool = True  # overlay.mp4
    plots: bool = True  # curves.png (with ground truth) or timeline.png (without)


@dataclass
class Config:
    seed: int = _bounded(0, 0, 2**63 - 1)
    device: str = "cpu"
    # torch's intra-op threads while tracking: PyTorch's CPU kernels (bilinear resizing among them) split their
    # work by thread and round differently at each count, so the boxes depend on it; it is part of the config
    # (and of every result's config.yaml) so that one config gives one track whoever runs it
    threads: int = _bounded(2, 1, 1024)
    data: DataConfig = field(default_factory=DataConfig)
    features: FeaturesConfig = field(default_factory=FeaturesConfig)
    fusion: FusionConfig = field(default_factory=FusionConfig)
    flow: FlowConfig = field(default_factory=FlowConfig)
    detection: DetectionConfig = field(default_factory=DetectionConfig)
    likelihood: LikelihoodConfig = field(default_factory=LikelihoodConfig)
    tracker: TrackerConfig = field(default_factory=TrackerConfig)
    attention: AttentionConfig = field(default_factory=AttentionConfig)
    template: TemplateConfig = field(default_factory=TemplateConfig)
    output: OutputConfig = field(default_factory=OutputConfig)

    def __post_init__(self) -> None:
        if len(self.fusion.features) != len(self.fusion.weights):
            raise ConfigError(
                f"fusion.weights: got {len(self.fusion.weights)} weights for {len(self.fusion.features)} "
                f"features {self.fusion.features}, allowed: one weight per feature"
            )
        if len(self.fusion.motion_features) != len(self.fusion.motion_weights):
            raise ConfigError(
                f"fusion.motion_weights: got {len(self.fusion.motion_weights)} weights for "
                f"{len(self.fusion.motion_features)} motion features {self.fusion.motion_features}, allowed: one "
                "weight per motion feature"
            )
        if self.template.proposals >= self.tracker.particles:
            raise ConfigError(
                f"template.proposals: got {self.template.proposals} for tracker.particles {self.tracker.particles}, "
                "allowed: fewer than the particles (the walk keeps the others)"
            )
        if self.template.update_every > 1 and self.template.translation_frames == "every":
            raise ConfigError(
                f"template.update_every: got {self.template.update_every} with template.translation_frames every, "
                "allowed: 1 there (the translation filter learns on every followed frame)")
        if self.template.channel_weights and self.template.reliability == "none":
            raise ConfigError("template.channel_weights: got true with template.reliability none, allowed: with "
                              "box or map (the weights are of CSR-DCF's per-channel filters)")
        if self.likelihood.displacement_frames == "doubted" and self.attention.confidence != "template":
            raise ConfigError("likelihood.displacement_frames: got doubted with attention.confidence "
                              f"{self.attention.confidence}, allowed: with template (the template doubts a frame)")
        if self.template.context_weight > 0 and self.template.reliability != "none":
            raise ConfigError("template.context_weight: got a context with template.reliability "
                              f"{self.template.reliability!r}; CACF's context is learnt by the unconstrained DCF "
                              "alone (set template.reliability: none, or template.context_weight: 0)")
        if self.template.translation_frames == "every" and self.template.reliability != "none":
            raise ConfigError("template.translation_frames: got every with template.reliability "
                              f"{self.template.reliability}, allowed: with none (the translation filter is the "
                              "unconstrained DCF)")
        if len(self.data.start_shift) != 2:
            raise ConfigError(f"data.start_shift: got {self.data.start_shift}, allowed: 2 numbers (x, y)")
        if len(self.tracker.motion_noise) != 4:
            raise ConfigError(
                f"tracker.motion_noise: got {self.tracker.motion_noise}, allowed: 4 numbers (x, y, w, h)"
            )


# --------------------------------------------------------------------------------------------------------
# checking values against type hints


def _describe(hint: Any, meta: dict[str, Any]) -> str:
    """What a field allows, in words, for error messages."""
    origin = typing.get_origin(hint)
    if origin is Literal:
        return "one of " + ", ".join(repr(a) for a in typing.get_args(hint))
    if origin in (typing.Union, types.UnionType):
        parts = [_describe(a, meta) for a in typing.get_args(hint) if a is not type(None)]
        return " or ".join(parts) + " or null"
    if meta.get("registry") and hint is str:
        return "one of " + ", ".join(repr(name) for name in registry_names(meta["registry"]))
    if origin is list:
        return "a list of " + _describe(typing.get_args(hint)[0], meta).replace("an ", "").replace("a ", "")
    name = {int: "an integer", float: "a number", bool: "true or false", str: "a string"}.get(hint, str(hint))
    if meta.get("odd"):
        name = "an odd integer"
    lo, hi = meta.get("min"), meta.get("max")
    if lo is not None and hi is not None:
        return f"{name} in [{lo}, {hi}]"
    if lo is not None:
        return f"{name} >= {lo}"
    if hi is not None:
        return f"{name} <= {hi}"
    return name


def _coerce(value: Any, hint: Any, meta: dict[str, Any], key: str) -> Any:
    def fail() -> typing.NoReturn:
        raise ConfigError(f"{key}: got {value!r}, allowed: {_describe(hint, meta)}")

    origin = typing.get_origin(hint)
    if origin in (typing.Union, types.UnionType):
        if value is None:
            return None
        (inner,) = [a for a in typing.get_args(hint) if a is not type(None)]
        try:
            return _coerce(value, inner, meta, key)
        except ConfigError:
            fail()
    if origin is Literal:
        if value not in typing.get_args(hint):
            fail()
        return value
    if origin is list:
        if not isinstance(value, (list, tuple)):
            fail()
        (inner,) = typing.get_args(hint)
        try:
            return [_coerce(v, inner, meta, key) for v in value]
        except ConfigError:
            fail()
    if hint is bool:
        if not isinstance(value, bool):
            fail()
        return value
    if hint is str:
        if not isinstance(value, str) or (meta.get("registry") and value not in registry_names(meta["registry"])):
            fail()
        return value
    if hint is int:
        if isinstance(value, bool) or not isinstance(value, int):
            fail()
    elif hint is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)) or value != value:
            fail()
        value = float(value)
    lo, hi = meta.get("min"), meta.get("max")
    if (lo is not None and value < lo) or (hi is not None and value > hi) or (meta.get("odd") and value % 2 == 0):
        fail()
    return value


def _build(cls: type, values: Any, prefix: str) -> Any:
    if values is None:
        values = {}
    if not isinstance(values, dict):
        raise ConfigError(f"{prefix.rstrip('.') or 'config'}: got {values!r}, allowed: a mapping of keys")
    hints = _type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls)}
    unknown = sorted(set(values) - set(fields))
    if unknown:
        raise ConfigError(
            f"{prefix}{unknown[0]}: unknown key, allowed keys here: {', '.join(sorted(fields))}"
        )
    kwargs = {}
    for name, value in values.items():
        hint, key = hints[name], prefix + name
        if dataclasses.is_dataclass(hint):
            kwargs[name] = _build(hint, value, key + ".")
        else:
            kwargs[name] = _coerce(value, hint, dict(fields[name].metadata), key)
    return cls(**kwargs)


def _set_dotted(tree: dict[str, Any], key: str, value: Any) -> None:
    parts = key.split(".")
    node = tree
    for part in parts[:-1]:
        child = node.setdefault(part, {})
        if not isinstance(child, dict):
            raise ConfigError(f"{key}: {part} is a value, not a section")
        node = child
    node[parts[-1]] = value


def _field_hint(key: str) -> Any:
    """The type hint of a dotted key, or None where the key does not exist (reported later, by _build)."""
    cls: Any = Config
    hint: Any = None
    for part in key.split("."):
        if not dataclasses.is_dataclass(cls):
            return None
        hints = _type_hints(cls)
        if part not in hints:
            return None
        hint = cls = hints[part]
    return hint


@functools.cache
def _type_hints(cls: type) -> dict[str, Any]:
    # resolving the string annotations is most of a section check's cost; stages check theirs per frame
    return typing.get_type_hints(cls)


def check_section(section: Any, key: str) -> Any:
    """Check a config section built in Python (a dataclass of this module, e.g. ``FlowConfig(win_size=5)``)
    as :func:`load_config` checks a file: every field's type, range and registry name; returns it.

    Raises:
        ConfigError: naming the dotted key (``flow.win_size: got -1, allowed: ...``).
    """
    if not dataclasses.is_dataclass(section) or isinstance(section, type):
        raise ConfigError(f"{key}: got {section!r}, allowed: a config section ({type(section).__name__} is not one)")
    hints = _type_hints(type(section))
    for item in dataclasses.fields(section):
        value, name = getattr(section, item.name), f"{key}.{item.name}"
        if dataclasses.is_dataclass(hints[item.name]):
            check_section(value, name)
        else:
            _coerce(value, hints[item.name], dict(item.metadata), name)
    return section


def section_arguments(function: Any, section: Any) -> dict[str, Any]:
    """The keyword arguments of ``function`` that a config section holds: every field of ``section`` named
    like one of ``function``'s parameters (lists as tuples, hashable). A stage calls its operator with them,
    so a setting is written once, in the section, and reaches the operator by its name.

    Example:
        >>> def contrast(field, levels=3, window=3): ...
        >>> section_arguments(contrast, ContrastConfig())
        {'levels': 6, 'window': 9}
    """
    parameters = inspect.signature(function).parameters
    return {
        item.name: tuple(value) if isinstance(value := getattr(section, item.name), list) else value
        for item in dataclasses.fields(section)
        if item.name in parameters
    }


def parse_override(text: str) -> tuple[str, Any]:
    """Split ``key.sub=value``; the value is read as YAML (``0.3``, ``true``, ``[1, 2]``, ``null``).

    A string field keeps the text as written, so ``data.path=2024`` stays the string ``"2024"``.
    """
    key, sep, raw = text.partition("=")
    key = key.strip()
    if not sep or not key:
        raise ConfigError(f"override {text!r}: expected key.sub=value")
    hint = _field_hint(key)
    if hint is str:
        return key, raw
    try:
        value = yaml.safe_load(raw) if raw.strip() else None
    except yaml.YAMLError:
        value = raw
    return key, value


def _read_tree(path: Path, chain: tuple[Path, ...] = ()) -> dict[str, Any]:
    """The key tree of a YAML config file, with its ``base:`` file's keys under its own (recursively)."""
    source = str(path)
    try:
        text = path.read_text()
    except FileNotFoundError:
        what = f" (the base of {chain[-1]})" if chain else ""
        raise ConfigError(f"{source}: config file does not exist{what}") from None
    except OSError as error:
        raise ConfigError(f"{source}: cannot read config file ({error.strerror})") from None
    try:
        loaded = yaml.safe_load(text)
    except yaml.YAMLError as error:
        mark = getattr(error, "problem_mark", None)
        where = f" line {mark.line + 1}" if mark is not None else ""
        raise ConfigError(f"{source}:{where} not valid YAML ({getattr(error, 'problem', error)})") from None
    if loaded is not None and not isinstance(loaded, dict):
        raise ConfigError(f"{source}: expected a mapping of keys at the top level")
    tree = loaded or {}
    if "base" not in tree:
        return tree
    base = tree.pop("base")
    if not isinstance(base, str) or not base:
        raise ConfigError(f"{source}: base: got {base!r}, allowed: the path of another config file (relative to this one)")
    base_path = (path.parent / base).resolve()
    if base_path in chain or base_path == path.resolve():
        raise ConfigError(f"{source}: base: {base} leads back to itself")
    merged = _read_tree(base_path, (*chain, path.resolve()))
    _merge_into(merged, tree)
    return merged


def _merge_into(tree: dict[str, Any], keys: dict[str, Any]) -> None:
    """Set ``keys`` over ``tree`` section by section (a key given replaces the base's; a section merges)."""
    for key, value in keys.items():
        if isinstance(value, dict) and isinstance(tree.get(key), dict):
            _merge_into(tree[key], value)
        else:
            tree[key] = value


def overrides_tree(overrides: typing.Sequence[str], tree: dict[str, Any] | None = None) -> dict[str, Any]:
    """``key.sub=value`` overrides set into ``tree`` (a new one when None) as nested sections; returns it (what a
    config YAML of just those keys holds).

    >>> overrides_tree(["fusion.weights=[0.5, 0.5]", "seed=3"])
    {'fusion': {'weights': [0.5, 0.5]}, 'seed': 3}
    """
    tree = {} if tree is None else tree
    for text in overrides:
        key, value = parse_override(text)
        _set_dotted(tree, key, value)
    return tree


CONFIGS = Path(__file__).resolve().parent / "configs"
"""The folder of the configs that ship with saltorch (package data); its ``sweeps/`` holds sweep specs."""


def named_configs() -> dict[str, Path]:
    """The configs that ship with saltorch: name -> file, the name being the file's path below :data:`CONFIGS`
    without ``.yaml`` (sweep specs, ``sweeps/``, are not configs).

    >>> names = named_configs()
    >>> "default" in names, "target_aware" in names, "ablations/target_aware_hog" in names
    (True, True, True)
    """
    files = sorted(CONFIGS.rglob("*.yaml"), key=lambda p: (len(p.relative_to(CONFIGS).parts), p.as_posix()))
    return {p.relative_to(CONFIGS).with_suffix("").as_posix(): p for p in files
            if p.relative_to(CONFIGS).parts[0] != "sweeps"}


def config_path(config: str | Path) -> Path:
    """The file a config argument means: a path to an existing file as given, else a name of
    :func:`named_configs` (``target_aware``).

    Raises:
        ConfigError: a path (it ends in ``.yaml`` or ``.yml``) that is not a file, or a name that is not a named
            config; one line, with the known names.
    """
    path = Path(config).expanduser()
    if path.is_file():
        return path
    if path.suffix.lower() in (".yaml", ".yml"):
        raise ConfigError(f"{config}: config file does not exist")
    named = named_configs()
    if str(config) in named:
        return named[str(config)]
    raise ConfigError(f"{config}: neither a config file nor a named config; known names: {', '.join(named)}")


def load_config(path: str | Path | None = None, overrides: typing.Sequence[str] = ()) -> Config:
    """Read a YAML config (or the defaults when ``path`` is None) and apply ``key.sub=value`` overrides;
    ``path`` may be the name of a config that ships with saltorch (:func:`named_configs`, e.g.
    ``"target_aware"``).

    A file may start from another: ``base: other.yaml`` (relative to the file) reads that one first and sets
    this file's keys over it, so an ablation states only what it changes.

    Raises:
        ConfigError: a missing or malformed file, an unknown key, a wrong type or an out-of-range value; the
            message starts with the file and names the key, the value given and what is allowed.
    """
    tree: dict[str, Any] = {}
    source = "config"
    if path is not None:
        source = str(path)
        tree = _read_tree(config_path(path))
    overrides_tree(overrides, tree)
    try:
        return _build(Config, tree, "")
    except ConfigError as error:
        raise ConfigError(f"{source}: {error}") from None


def config_to_dict(config: Config) -> dict[str, Any]:
    return dataclasses.asdict(config)


def dump_config(config: Config) -> str:
    """The resolved config as YAML; :func:`load_config` reads it back to an equal config."""
    stream = io.StringIO()
    yaml.safe_dump(config_to_dict(config), stream, sort_keys=False, default_flow_style=None)
    return stream.getvalue()
