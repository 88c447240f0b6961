"""From frames to the saliency map F: the feature maps (PAPER.md sections 1, 2), the choice between the
static and the motion set, and their fusion (section 3, eqs. 10 and 11).

* Static features: :data:`STATIC_FEATURES` names every static feature the config can ask for and builds its
  operator from the features config; :class:`StaticSaliency` computes the chosen maps for a batch of frames
  and fuses them with fixed weights (the paper's 0.3 / 0.45 / 0.25 for local / regional / global). A learned
  map (``fusion.learned``: an ``nn.Module`` named by import path, :func:`load_learned_map`) joins them as one
  more feature.
* Motion features (eqs. 7-9): :data:`MOTION_FEATURES` builds the same three operators (contrast,
  center-surround histogram, GMM spatial distribution) for the dense motion field ``(B, 2, H, W)``, from the
  ``features.motion`` config section; :class:`MotionSaliency` goes from frame pairs to the field and its maps.
* Selection (section 3): :func:`frame_difference_motion` measures the smoothed frame difference over the
  border band and the whole image; :func:`select_features` turns it into static / motion codes.
* Weights (eqs. 10, 11): :func:`saliency_ratio_weights` (the saliency ratio of each map inside the enlarged
  previous box) and :func:`adaptive_fuse`.
"""

from __future__ import annotations

import importlib
import importlib.resources
import math
from collections.abc import Callable, Sequence
from functools import partial
from typing import Literal

import torch
import torch.nn.functional as F
from kornia.color import rgb_to_grayscale
from kornia.filters import filter2d_separable, get_gaussian_kernel1d

from saltorch.config import (
    FeaturesConfig,
    FlowConfig,
    FusionConfig,
    MotionFeaturesConfig,
    check_section,
    section_arguments,
)
from saltorch.errors import ConfigError
from saltorch.saliency.features.color import to_color_space
from saltorch.saliency.features.contrast import multi_scale_contrast
from saltorch.saliency.features.distribution import color_spatial_distribution, gmm_spatial_distribution
from saltorch.saliency.features.flow import motion_field
from saltorch.saliency.features.histogram import center_surround_histogram
from saltorch.saliency.features.integral import box_sum, integral_image
from saltorch.saliency.features.utils import cached_tensors, check_field, min_max_normalize, shrink_to_side

__all__ = [
    "BOTH",
    "DEFAULT_BAND",
    "DEFAULT_BORDER_THRESHOLD",
    "DEFAULT_SMOOTHING",
    "DEFAULT_WHOLE_THRESHOLD",
    "FEATURE_SETS",
    "MOTION",
    "MOTION_FEATURES",
    "STATIC",
    "STATIC_FEATURES",
    "ColorFeature",
    "MotionSaliency",
    "StaticSaliency",
    "adaptive_fuse",
    "checkpoint_path",
    "enlarge_boxes",
    "frame_difference_motion",
    "fuse_maps",
    "load_learned_map",
    "relative_motion",
    "saliency_ratio_weights",
    "select_features",
]

FeatureOperator = Callable[[torch.Tensor], torch.Tensor]

# value ranges of the colour spaces of saltorch.saliency.features.color, for the histogram bins
_COLOR_RANGES = {"rgb": (0.0, 1.0), "lab": ((0.0, 1.0), (-1.0, 1.0), (-1.0, 1.0))}


def fuse_maps(maps: torch.Tensor, weights: torch.Tensor) -> torch.Tensor:
    """``F = sum_k w_k f_k``, normalised to [0, 1] per frame.

    Args:
        maps: ``(B, K, H, W)`` feature maps, one channel per feature, each in [0, 1].
        weights: ``(K,)`` or ``(B, K)`` non-negative weights (normalised here to sum 1).

    Returns:
        ``(B, 1, H, W)`` fused map in [0, 1]; differentiable in maps and weights.
    """
    check_field(maps, "maps")
    weights = torch.as_tensor(weights, dtype=maps.dtype, device=maps.device)
    if weights.dim() == 1:
        weights = weights.expand(maps.shape[0], -1)
    if weights.shape != maps.shape[:2]:
        raise ValueError(f"weights: expected (K={maps.shape[1]},) or (B, K), got {tuple(weights.shape)}")
    if (weights < 0).any() or (weights.sum(-1) <= 0).any():
        raise ValueError(f"weights: expected non-negative weights with a positive sum, got {weights.tolist()}")
    weights = weights / weights.sum(dim=-1, keepdim=True)
    fused = (maps * weights[:, :, None, None]).sum(dim=1, keepdim=True)
    return min_max_normalize(fused)


class ColorFeature:
    """A static feature operator that reads the frames in one colour space at a working size.

    The frames are shrunk to ``working_side`` first and converted there (Lab conversion of a full frame
    costs as much as a feature map), the map is resized back to the frames' size. :class:`StaticSaliency`
    shares the shrunk, converted frames between the features that ask for the same size and space.
    """

    def __init__(self, operator: FeatureOperator, space: str, working_side: int | None = None) -> None:
        self.operator, self.space, self.working_side = operator, space, working_side

    def prepare(self, frames: torch.Tensor) -> torch.Tensor:
        return to_color_space(shrink_to_side(frames, self.working_side), self.space)

    def finish(self, field: torch.Tensor, size: tuple[int, int]) -> torch.Tensor:
        maps = self.operator(field)
        if maps.shape[-2:] != size:
            maps = F.interpolate(maps, size=size, mode="bilinear", align_corners=False).clamp(0, 1)
        return maps

    def __call__(self, frames: torch.Tensor) -> torch.Tensor:
        return self.finish(self.prepare(frames), tuple(frames.shape[-2:]))


def _contrast(features) -> FeatureOperator:
    settings = features.contrast
    operator = partial(multi_scale_contrast, **section_arguments(multi_scale_contrast, settings))
    return ColorFeature(operator, settings.color_space, settings.working_side)


def _center_surround(features) -> FeatureOperator:
    settings = features.center_surround
    operator = partial(center_surround_histogram, value_range=_COLOR_RANGES[settings.color_space],
                       **section_arguments(center_surround_histogram, settings))
    return ColorFeature(operator, settings.color_space, settings.working_side)


def _distribution_segmentation(features) -> FeatureOperator:
    settings = features.distribution.segmentation
    operator = partial(color_spatial_distribution, **section_arguments(color_spatial_distribution, settings))
    return ColorFeature(operator, "rgb")  # the paper segments the R, G and B channels


def _distribution_gmm(features) -> FeatureOperator:
    settings = features.distribution.gmm
    operator = partial(gmm_spatial_distribution, **section_arguments(gmm_spatial_distribution, settings))
    return ColorFeature(operator, settings.color_space, settings.working_side)


def _distribution(features) -> FeatureOperator:
    method = features.distribution.method
    return _distribution_segmentation(features) if method == "segmentation" else _distribution_gmm(features)


STATIC_FEATURES: dict[str, Callable[..., FeatureOperator]] = {
    "contrast": _contrast,  # eq. 4, local
    "center_surround": _center_surround,  # eq. 5, regional
    "distribution": _distribution,  # eq. 6 or [Liu07]'s GMM, global: features.distribution.method
    "distribution_segmentation": _distribution_segmentation,
    "distribution_gmm": _distribution_gmm,
}


def checkpoint_path(text: str):
    """Where a ``fusion.learned.checkpoint`` lies: ``"package:relative/path"`` (a file shipped inside an
    importable package, e.g. ``"saltorch:checkpoints/tiny_saliency_ecssd.pt"``), else a file path as given.

    Raises:
        ConfigError: naming ``fusion.learned.checkpoint``: a package that cannot be imported.
    """
    package, separator, inside = text.partition(":")
    # one letter before the colon is a drive (C:\...), not a package
    if not separator or len(package) < 2 or not all(part.isidentifier() for part in package.split(".")):
        return text
    try:
        return importlib.resources.files(package).joinpath(inside)
    except ModuleNotFoundError:
        raise ConfigError(f"fusion.learned.checkpoint: {text}: no package {package!r} to find {inside!r} in") from None


def load_learned_map(settings) -> torch.nn.Module:
    """The learned saliency map a ``fusion.learned`` config entry names, its checkpoint loaded, in eval mode.

    Args:
        settings: a :class:`~saltorch.config.LearnedMapConfig` (or anything with ``module`` and
            ``checkpoint``): ``module`` ``"package.module:Class"``, an ``nn.Module`` subclass built with no
            arguments; ``checkpoint`` a ``state_dict`` file (``torch.save(net.state_dict(), path)``), a path
            or a file shipped in a package (:func:`checkpoint_path`), or None (the module's own initial weights).

    Raises:
        ConfigError: naming ``fusion.learned.module`` or ``fusion.learned.checkpoint``: a malformed path, a
            module or class that cannot be imported, a class that is not an ``nn.Module`` or cannot be built
            with no arguments, a missing or unreadable checkpoint, or one whose keys or shapes do not fit.
    """
    path = settings.module
    if not isinstance(path, str) or path.count(":") != 1 or not all(path.split(":")):
        raise ConfigError(f"fusion.learned.module: got {path!r}, allowed: an import path 'package.module:Class'")
    module_name, class_name = path.split(":")
    try:
        module = importlib.import_module(module_name)
    except Exception as error:  # an import runs arbitrary code: any failure is the path's fault
        raise ConfigError(f"fusion.learned.module: cannot import {module_name!r} ({type(error).__name__}: {error})") from None
    cls = getattr(module, class_name, None)
    if cls is None:
        raise ConfigError(f"fusion.learned.module: {module_name!r} has no {class_name!r}")
    if not (isinstance(cls, type) and issubclass(cls, torch.nn.Module)):
        raise ConfigError(f"fusion.learned.module: {path!r} is not a torch.nn.Module class")
    try:
        net = cls()
    except Exception as error:
        raise ConfigError(f"fusion.learned.module: cannot build {path}() with no arguments ({error})") from None
    if settings.checkpoint is not None:
        try:
            state = torch.load(checkpoint_path(settings.checkpoint), map_location="cpu", weights_only=True)
        except FileNotFoundError:
            raise ConfigError(f"fusion.learned.checkpoint: {settings.checkpoint}: file does not exist") from None
        except Exception as error:
            raise ConfigError(f"fusion.learned.checkpoint: {settings.checkpoint}: cannot read ({error})") from None
        try:
            net.load_state_dict(state)
        except Exception as error:  # wrong keys or shapes (RuntimeError), not a mapping (TypeError, ...)
            first = str(error).strip().splitlines()[0]
            raise ConfigError(f"fusion.learned.checkpoint: {settings.checkpoint} does not fit {path} ({first})") from None
    return net.eval()


class StaticSaliency(torch.nn.Module):
    """The static feature maps of frames and their fixed-weight fusion.

    Args:
        features: the ``features`` section (:class:`~saltorch.config.FeaturesConfig`, settings of every
            operator); ``None``: the config's defaults.
        names: the features to compute, keys of :data:`STATIC_FEATURES`, in order (``None``:
            ``fusion.features``'s default).
        weights: one non-negative fusion weight per name (``None``: ``fusion.weights``'s default, the paper's
            0.3 / 0.45 / 0.25).
        learned: a :class:`~saltorch.config.LearnedMapConfig` (``fusion.learned``); when its ``module`` is
            set, the module's map is one more feature, after ``names``: :attr:`names` gets its ``name`` and
            :attr:`weights` its ``weight`` appended (fusion renormalises the whole list to sum 1). The map is
            computed in the caller's grad mode, so it can be trained through the fusion.

    Shapes: ``forward(frames (B, 3, H, W) RGB in [0, 1]) -> (maps (B, K, H, W), fused (B, 1, H, W))``.
    """

    def __init__(
        self, features=None, names: Sequence[str] | None = None, weights: Sequence[float] | None = None, learned=None
    ) -> None:
        super().__init__()
        features = check_section(FeaturesConfig() if features is None else features, "features")
        defaults = FusionConfig()
        names = defaults.features if names is None else names
        weights = defaults.weights if weights is None and len(names) == len(defaults.features) else weights
        unknown = [name for name in names if name not in STATIC_FEATURES]
        if unknown:
            raise ValueError(f"names: unknown features {unknown}, known: {sorted(STATIC_FEATURES)}")
        if weights is None or len(weights) != len(names):
            raise ValueError(f"weights: expected {len(names)}, one per feature, got {weights}")
        self.names = list(names)
        self.operators = {name: STATIC_FEATURES[name](features) for name in self.names}
        weights = list(weights)
        self.learned_map: torch.nn.Module | None = None
        if learned is not None and learned.module is not None:
            if learned.name in self.names or not learned.name:
                raise ConfigError(
                    f"fusion.learned.name: got {learned.name!r}, allowed: a name other than the features {self.names}"
                )
            self.learned_map = load_learned_map(learned)
            self.learned_path = learned.module
            self.names.append(learned.name)
            weights.append(learned.weight)
        self.register_buffer("weights", torch.tensor(weights, dtype=torch.float32))

    @classmethod
    def from_config(cls, config) -> StaticSaliency:
        """The static maps a whole :class:`~saltorch.config.Config` asks for: ``features``, ``fusion.features``
        with ``fusion.weights``, plus ``fusion.learned`` when it names a module."""
        fusion = config.fusion
        return cls(config.features, fusion.features, fusion.weights, fusion.learned)

    def feature_maps(self, frames: torch.Tensor) -> torch.Tensor:
        """``(B, K, H, W)``: the maps of :attr:`names`, each in [0, 1]."""
        check_field(frames, "frames")
        if frames.shape[1] != 3:
            raise ValueError(f"frames: expected RGB (B, 3, H, W), got {tuple(frames.shape)}")
        size = tuple(frames.shape[-2:])
        prepared: dict[tuple, torch.Tensor] = {}
        maps = []
        for feature in self.operators.values():  # the hand-made maps; the learned one (if any) comes last
            key = (feature.space, feature.working_side)
            if key not in prepared:
                prepared[key] = feature.prepare(frames)
            maps.append(feature.finish(prepared[key], size))
        if self.learned_map is not None:
            maps.append(self.learned_feature(frames))
        return torch.cat(maps, dim=1)

    def learned_feature(self, frames: torch.Tensor) -> torch.Tensor:
        """``(B, 1, H, W)``: the learned map of frames ``(B, 3, H, W)`` (``fusion.learned``), checked."""
        learned = self.learned_map(frames)
        expected = (frames.shape[0], 1, *frames.shape[-2:])
        if not isinstance(learned, torch.Tensor) or tuple(learned.shape) != expected:
            got = tuple(learned.shape) if isinstance(learned, torch.Tensor) else type(learned).__name__
            raise ConfigError(
                f"fusion.learned.module: {self.learned_path} returned {got} for frames {tuple(frames.shape)}, "
                f"expected (B, 1, H, W) = {expected}"
            )
        return learned.to(frames.dtype)

    def forward(self, frames: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        maps = self.feature_maps(frames)
        return maps, fuse_maps(maps, self.weights.to(maps))


# --------------------------------------------------------------------------------------------------------
# motion features (PAPER.md section 2, eqs. 7-9): the static operators on the dense motion field


def _check_motion_field(field: torch.Tensor) -> None:
    if not isinstance(field, torch.Tensor) or field.dim() != 4 or field.shape[1] != 2:
        got = tuple(field.shape) if isinstance(field, torch.Tensor) else type(field).__name__
        raise ValueError(f"field: expected a motion field (B, 2, H, W) of (dx, dy) pixels, got {got}")
    if not field.is_floating_point():
        raise ValueError(f"field: expected a floating dtype, got {field.dtype}")
    if field.numel():
        low, high = torch.aminmax(field)  # one pass; NaN propagates (isfinite(field).all() takes three)
        if not bool(torch.isfinite(low) & torch.isfinite(high)):
            raise ValueError("field: contains NaN or inf")


def relative_motion(field: torch.Tensor) -> torch.Tensor:
    """How much anything in the field moves against the rest: ``max_p ||M(p) - mean_q M(q)||`` per frame.

    Args:
        field: ``(B, 2, H, W)`` displacements in pixels.

    Returns:
        ``(B,)`` pixels, >= 0: 0 for a zero or uniform field (still scene, pure translation of the view).
        Not differentiated (it only gates the maps).

    Example:
        >>> field = torch.zeros(1, 2, 8, 8); field[0, 0, 2:4, 2:4] = 3.0
        >>> round(float(relative_motion(field)), 4)  # the patch against the mean motion 3 * 4 / 64
        2.8125
    """
    _check_motion_field(field)
    return _relative_motion(field)


def _relative_motion(field: torch.Tensor) -> torch.Tensor:
    with torch.no_grad():
        deviation = field - field.mean(dim=(-2, -1), keepdim=True)
        return deviation.square_().sum(dim=1).flatten(1).amax(dim=1).sqrt_()


class _GatedOperator:
    """A motion feature operator: ``operator`` on the frames whose field moves by more than
    ``min_relative_motion`` pixels (:data:`MOTION_FEATURES`), all-zero maps on the others."""

    def __init__(self, operator: FeatureOperator, min_relative_motion: float) -> None:
        self.operator, self.min_relative_motion = operator, float(min_relative_motion)

    def __call__(self, field: torch.Tensor) -> torch.Tensor:
        _check_motion_field(field)
        return self.apply(field, self.moving(field))

    def moving(self, field: torch.Tensor) -> torch.Tensor:
        """``(B,)`` bool: the frames whose field moves by more than ``min_relative_motion`` (unchecked field)."""
        return _relative_motion(field) > self.min_relative_motion

    def apply(self, field: torch.Tensor, moving: torch.Tensor) -> torch.Tensor:
        """The maps ``(B, 1, H, W)`` of a checked field, given :meth:`moving`; only moving frames are computed."""
        batch, _, height, width = field.shape
        if field.numel() == 0 or not bool(moving.any()):
            return field.new_zeros(batch, 1, height, width)
        if bool(moving.all()):
            return self.operator(field)
        index = moving.nonzero().squeeze(1)
        maps = self.operator(field.index_select(0, index))
        return maps.new_zeros(batch, 1, height, width).index_copy(0, index, maps)


def _motion_contrast(motion) -> FeatureOperator:
    operator = partial(multi_scale_contrast, **section_arguments(multi_scale_contrast, motion.contrast))
    return _GatedOperator(operator, motion.min_relative_motion)


def _motion_center_surround(motion) -> FeatureOperator:
    settings = motion.center_surround
    operator = partial(center_surround_histogram, value_range=(-settings.range, settings.range),
                       **section_arguments(center_surround_histogram, settings))
    return _GatedOperator(operator, motion.min_relative_motion)


def _motion_distribution(motion) -> FeatureOperator:
    settings = motion.distribution
    operator = partial(gmm_spatial_distribution, **section_arguments(gmm_spatial_distribution, settings))
    return _GatedOperator(operator, motion.min_relative_motion)


MOTION_FEATURES: dict[str, Callable[..., FeatureOperator]] = {
    "motion_contrast": _motion_contrast,  # eq. 7, local
    "motion_center_surround": _motion_center_surround,  # eq. 8, regional
    "motion_distribution": _motion_distribution,  # eq. 9, global
}
"""Motion feature builders, ``builder(motion) -> operator(field (B, 2, H, W)) -> (B, 1, H, W) in [0, 1]``.

``motion`` is the ``features.motion`` section (:class:`~saltorch.config.MotionFeaturesConfig`). Each operator
is the static one of :data:`STATIC_FEATURES` applied to the field, gated by ``min_relative_motion`` (a field
that nowhere moves against its own mean by more than that many pixels, a still scene or a pure pan, gets
all-zero maps instead of its min-max normalised noise); a zero or uniform field gives an all-zero map, never
NaN. The eq. 8 histogram bins displacements over ``(-range, range)`` pixels per axis, larger ones clamped into
the end bins; its ``bins`` are odd so that zero motion sits in the middle of a bin, not on an edge where
Lucas-Kanade noise would split a still background into two bins."""


def _check_frame_pair(prev: torch.Tensor, frames: torch.Tensor | None, channels: tuple[int, ...]) -> None:
    if frames is None:
        raise ValueError("frames: a frame pair is needed (prev_frames I_{t-1}, frames I_t); got a single batch")
    check_field(prev, "prev_frames")
    check_field(frames, "frames")
    for name, tensor in (("prev_frames", prev), ("frames", frames)):
        if tensor.shape[1] not in channels:
            wanted = " or ".join(f"(B, {c}, H, W)" for c in channels)
            raise ValueError(f"{name}: expected {wanted}, got {tuple(tensor.shape)}")
    if prev.shape != frames.shape:
        raise ValueError(
            f"prev_frames and frames: expected the same shape (one previous frame per frame), got "
            f"{tuple(prev.shape)} and {tuple(frames.shape)}"
        )
    if prev.dtype != frames.dtype or prev.device != frames.device:
        raise ValueError(
            f"prev_frames and frames: expected the same dtype and device, got {prev.dtype} on {prev.device} "
            f"and {frames.dtype} on {frames.device}"
        )
    if prev.shape[0] < 1:
        raise ValueError(f"frames: expected at least one frame pair, got {tuple(frames.shape)}")


class MotionSaliency(torch.nn.Module):
    """The dense motion field of frame pairs and its motion feature maps (eqs. 7-9).

    Args:
        flow: the ``flow`` section (:class:`~saltorch.config.FlowConfig`): Lucas-Kanade and the splat of
            :func:`~saltorch.saliency.features.flow.motion_field`; the config's defaults when ``None``.
        motion: the ``features.motion`` section (:class:`~saltorch.config.MotionFeaturesConfig`).
        names: the maps to compute, keys of :data:`MOTION_FEATURES`, in order (``None``: the config's
            ``fusion.motion_features``, all three, local / regional / global).

    Shapes: ``forward(prev_frames (B, 3, H, W), frames (B, 3, H, W)) -> (maps (B, K, H, W), field (B, 2, H, W))``;
    RGB in [0, 1], ``prev_frames[b]`` the frame before ``frames[b]``. The field lives on ``frames`` (the splat
    is centred on the tracked positions, :func:`~saltorch.saliency.features.flow.motion_field`'s default), in pixels.
    Lucas-Kanade is not differentiable; the maps are, in the field (:meth:`feature_maps`).

    Example:
        >>> from saltorch.config import FlowConfig
        >>> prev = torch.rand(1, 3, 64, 64); module = MotionSaliency(FlowConfig(max_points=50))
        >>> maps, field = module(prev, prev)  # a still pair: zero motion, zero maps
        >>> maps.shape, field.shape, float(maps.abs().max())
        (torch.Size([1, 3, 64, 64]), torch.Size([1, 2, 64, 64]), 0.0)
    """

    def __init__(self, flow=None, motion=None, names: Sequence[str] | None = None) -> None:
        super().__init__()
        self.flow = check_section(FlowConfig() if flow is None else flow, "flow")
        self.motion = check_section(
            MotionFeaturesConfig() if motion is None else motion, "features.motion"
        )
        names = FusionConfig().motion_features if names is None else names
        unknown = [name for name in names if name not in MOTION_FEATURES]
        if unknown or not names:
            raise ValueError(f"names: expected one or more of {sorted(MOTION_FEATURES)}, got {list(names)}")
        self.names = list(names)
        self.operators = {name: MOTION_FEATURES[name](self.motion) for name in self.names}

    @classmethod
    def from_config(cls, config) -> MotionSaliency:
        """The motion maps a whole :class:`~saltorch.config.Config` asks for: ``flow``, ``features.motion``
        and ``fusion.motion_features``."""
        return cls(config.flow, config.features.motion, config.fusion.motion_features)

    def motion_field(self, prev_frames: torch.Tensor, frames: torch.Tensor | None = None) -> torch.Tensor:
        """``(B, 2, H, W)``: the dense motion field from ``prev_frames`` to ``frames``, in pixels."""
        _check_frame_pair(prev_frames, frames, (3,))
        flow = self.flow
        field, _, _, _ = motion_field(
            rgb_to_grayscale(prev_frames),
            rgb_to_grayscale(frames),
            points=flow.points,
            backend=flow.backend,
            sigma=flow.sigma,
            min_weight=flow.min_weight,
            max_points=flow.max_points,
            spacing=flow.spacing,
            margin=flow.margin,
            win_size=flow.win_size,
            levels=flow.levels,
        )
        return field

    def feature_maps(self, field: torch.Tensor) -> torch.Tensor:
        """``(B, K, H, W)``: the maps of :attr:`names` of a motion field ``(B, 2, H, W)``, each in [0, 1]."""
        _check_motion_field(field)
        moving = _relative_motion(field) > self.motion.min_relative_motion  # once for every map
        maps = []
        for name in self.names:
            operator = self.operators[name]
            maps.append(operator.apply(field, moving) if isinstance(operator, _GatedOperator) else operator(field))
        return torch.cat(maps, dim=1)

    def forward(
        self, prev_frames: torch.Tensor, frames: torch.Tensor | None = None
    ) -> tuple[torch.Tensor, torch.Tensor]:
        field = self.motion_field(prev_frames, frames)
        return self.feature_maps(field), field


# --------------------------------------------------------------------------------------------------------
# selection (section 3): static or motion features


STATIC, MOTION, BOTH = 0, 1, 2
"""Codes of :func:`select_features`."""
FEATURE_SETS = ("static", "motion", "both")
"""``FEATURE_SETS[code]`` names a code of :func:`select_features`."""

DEFAULT_BAND = 0.1
DEFAULT_SMOOTHING = 2.0
# between the still and the moving cameras' border differences (`benchmarks/motion_speed.py --selection`;
# the figures in docs/settings.md); see select_features
DEFAULT_BORDER_THRESHOLD = 0.003
DEFAULT_WHOLE_THRESHOLD = 0.0001


def frame_difference_motion(
    prev_frames: torch.Tensor,
    frames: torch.Tensor | None = None,
    band: float = DEFAULT_BAND,
    sigma: float = DEFAULT_SMOOTHING,
) -> tuple[torch.Tensor, torch.Tensor]:
    """Mean absolute difference of the Gaussian-smoothed grey frames over the border band and the whole image.

    ``D = |G_sigma * I_{t-1} - G_sigma * I_t|`` (grey levels in [0, 1], kornia's ``rgb_to_grayscale``; the blur
    is linear, so it is applied once, to the difference, with a reflected border). The border band ("margin",
    standing for the background) is every pixel less than ``round(band * min(H, W))`` pixels (at least 1) from
    an edge of the frame.

    Args:
        prev_frames: ``(B, 3, H, W)`` RGB (or ``(B, 1, H, W)`` grey) ``I_{t-1}`` in [0, 1].
        frames: ``(B, 3, H, W)`` (or grey) ``I_t``, the same shape.
        band: width of the border band as a fraction of the short side, in (0, 0.5] (0.5: the whole frame).
        sigma: standard deviation of the Gaussian smoothing in pixels (kernel side ``2 ceil(3 sigma) + 1``);
            0: no smoothing.

    Returns:
        ``border`` ``(B,)`` and ``whole`` ``(B,)``: mean ``D`` over the band and over the image, in [0, 1].

    Example:
        >>> prev = torch.zeros(1, 3, 40, 40); frames = prev.clone(); frames[..., 15:25, 15:25] = 1.0
        >>> border, whole = frame_difference_motion(prev, frames, band=0.1, sigma=0.0)
        >>> float(border), float(whole)
        (0.0, 0.0625)
    """
    _check_frame_pair(prev_frames, frames, (1, 3))
    if isinstance(band, bool) or not isinstance(band, (int, float)) or not 0 < band <= 0.5:
        raise ValueError(f"band: expected a fraction of the short side in (0, 0.5], got {band!r}")
    if isinstance(sigma, bool) or not isinstance(sigma, (int, float)) or not (math.isfinite(sigma) and sigma >= 0):
        raise ValueError(f"sigma: expected a finite number >= 0 (pixels), got {sigma!r}")
    if frames.shape[1] == 3:
        difference = rgb_to_grayscale(prev_frames) - rgb_to_grayscale(frames)
    else:
        difference = prev_frames - frames
    height, width = difference.shape[-2:]
    if sigma > 0:
        side = 2 * math.ceil(3.0 * sigma) + 1
        # a kernel wider than the frame cannot reflect: replicate instead
        border_type = "reflect" if side <= min(height, width) else "replicate"
        kernel = _gaussian_kernel(side, float(sigma), difference.device, difference.dtype)
        difference = filter2d_separable(difference, kernel, kernel, border_type=border_type)
    difference = difference.abs()[:, 0]
    in_band, count = _border_band(height, width, max(1, round(band * min(height, width))), difference.device,
                                  difference.dtype)
    border = (difference * in_band).sum(dim=(-2, -1)) / count
    return border, difference.mean(dim=(-2, -1))


@cached_tensors(maxsize=16)
def _border_band(height: int, width: int, reach: int, device: torch.device,
                 dtype: torch.dtype) -> tuple[torch.Tensor, torch.Tensor]:
    """The ``(H, W)`` 0 / 1 mask of the pixels less than ``reach`` from an edge, and its pixel count (a 0-dim
    tensor), made once per frame size: the scene-cut test asks for it on every frame."""
    rows = torch.arange(height, device=device).view(-1, 1)
    cols = torch.arange(width, device=device).view(1, -1)
    in_band = ((rows < reach) | (rows >= height - reach) | (cols < reach) | (cols >= width - reach)).to(dtype)
    return in_band, in_band.sum()


@cached_tensors(maxsize=16)
def _gaussian_kernel(side: int, sigma: float, device: torch.device, dtype: torch.dtype) -> torch.Tensor:
    """kornia's ``(1, side)`` Gaussian kernel, as ``gaussian_blur2d`` builds it, made once: the frame-difference
    test runs on every frame, and building the kernel took longer than blurring a half-size frame with it."""
    return get_gaussian_kernel1d(side, torch.tensor([[sigma]], device=device, dtype=dtype))


def select_features(
    border: torch.Tensor,
    whole: torch.Tensor,
    border_threshold: float = DEFAULT_BORDER_THRESHOLD,
    whole_threshold: float = DEFAULT_WHOLE_THRESHOLD,
    mode: Literal["auto", "static", "motion", "both"] = "auto",
) -> torch.Tensor:
    """Which feature set each frame uses (section 3): :data:`STATIC`, :data:`MOTION` or :data:`BOTH` codes.

    ``mode='auto'``: the motion set where the background is still and the scene moves,
    ``border < border_threshold`` and ``whole > whole_threshold``; the static set otherwise (both still: nothing
    to see in motion; both moving: the camera moves and the motion field is mostly the camera's).
    ``'static'``, ``'motion'``, ``'both'`` force that set for every frame. ``FEATURE_SETS[code]`` names a code.

    The default thresholds (smoothing 2 px, band 0.1 of the short side, grey levels in [0, 1]) sit between
    the still and the moving cameras' statistics of ``benchmarks/motion_speed.py --selection``: ``border``
    is 0 on a still synthetic camera and small on real still cameras (JPEG and sensor noise), larger under any
    camera motion or a global change of light; ``whole`` is above 1e-4 whenever anything moves. The figures,
    per clip, are in docs/settings.md.

    Args:
        border: ``(B,)`` mean smoothed frame difference over the border band (:func:`frame_difference_motion`).
        whole: ``(B,)`` the same over the whole image.
        border_threshold: the border is still below this.
        whole_threshold: the scene moves above this.
        mode: ``'auto'``, ``'static'``, ``'motion'`` or ``'both'``.

    Returns:
        ``(B,)`` long codes on ``border``'s device.

    Example:
        >>> codes = select_features(torch.tensor([0.0, 0.02, 0.0]), torch.tensor([0.003, 0.03, 0.0]))
        >>> [FEATURE_SETS[c] for c in codes.tolist()]
        ['motion', 'static', 'static']
    """
    border, whole = torch.as_tensor(border), torch.as_tensor(whole)
    if border.dim() != 1 or border.shape != whole.shape:
        shapes = f"{tuple(border.shape)} and {tuple(whole.shape)}"
        raise ValueError(f"border, whole: expected two (B,) tensors, got {shapes}")
    for name, value in (("border_threshold", border_threshold), ("whole_threshold", whole_threshold)):
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not (math.isfinite(value) and value >= 0):
            raise ValueError(f"{name}: expected a finite number >= 0, got {value!r}")
    forced = {"static": STATIC, "motion": MOTION, "both": BOTH}
    if mode in forced:
        return torch.full(border.shape, forced[mode], dtype=torch.long, device=border.device)
    if mode != "auto":
        raise ValueError(f"mode: expected 'auto', 'static', 'motion' or 'both', got {mode!r}")
    motion = (border < border_threshold) & (whole.to(border.device) > whole_threshold)
    return motion.long() * MOTION + (~motion).long() * STATIC


# --------------------------------------------------------------------------------------------------------
# saliency-ratio weights (eqs. 10, 11)

# a map whose saliency lies all inside the box has SR = inside / (this * H * W): large but finite
_OUTSIDE_FLOOR = 1e-6


def enlarge_boxes(boxes: torch.Tensor, enlarge: float, size: tuple[int, int]) -> torch.Tensor:
    """Boxes scaled by ``enlarge`` about their centres (width and height each), clipped to the frame.

    Args:
        boxes: ``(..., 4)`` ``(x, y, w, h)`` pixels, 0-based, continuous (pixel ``i`` covers ``[i, i + 1)``).
        enlarge: scale factor, > 0 (1: the box itself).
        size: ``(H, W)`` of the frame.

    Returns:
        ``(..., 4)`` boxes inside ``[0, W] x [0, H]`` (a box wholly outside the frame gets a zero width or height).

    Example:
        >>> enlarge_boxes(torch.tensor([[2.0, 2.0, 4.0, 4.0], [0.0, 0.0, 4.0, 2.0]]), 1.5, (10, 10)).tolist()
        [[1.0, 1.0, 6.0, 6.0], [0.0, 0.0, 5.0, 2.5]]
    """
    number = isinstance(enlarge, (int, float)) and not isinstance(enlarge, bool)
    if not number or not (math.isfinite(enlarge) and enlarge > 0):
        raise ValueError(f"enlarge: expected a finite factor > 0, got {enlarge!r}")
    height, width = size
    x, y, w, h = boxes.unbind(-1)
    cx, cy = x + 0.5 * w, y + 0.5 * h
    half_w, half_h = 0.5 * enlarge * w, 0.5 * enlarge * h
    x0, x1 = (cx - half_w).clamp(0, width), (cx + half_w).clamp(0, width)
    y0, y1 = (cy - half_h).clamp(0, height), (cy + half_h).clamp(0, height)
    return torch.stack([x0, y0, x1 - x0, y1 - y0], dim=-1)


def _check_boxes(boxes: torch.Tensor, batch: int, allow_nan: bool = False) -> torch.Tensor:
    if not isinstance(boxes, torch.Tensor):
        raise ValueError(f"boxes: expected a tensor (B, 4) as x, y, w, h, got {type(boxes).__name__}")
    if boxes.shape != (batch, 4):
        got = tuple(boxes.shape)
        raise ValueError(f"boxes: expected (B={batch}, 4) as x, y, w, h (one previous box per frame), got {got}")
    finite = torch.isfinite(boxes)
    if not allow_nan and not finite.all():
        raise ValueError(f"boxes: expected finite boxes, got {boxes[~finite.all(-1)].tolist()}")
    rows = finite.all(-1)
    if (boxes[rows][:, 2:] < 0).any():
        raise ValueError(f"boxes: expected non-negative widths and heights, got {boxes[rows].tolist()}")
    return boxes if boxes.is_floating_point() else boxes.float()


def _saliency_ratios(maps: torch.Tensor, boxes: torch.Tensor, enlarge: float) -> torch.Tensor:
    """``SR_k`` (B, K) in float64 for checked maps and finite boxes."""
    height, width = maps.shape[-2:]
    region = enlarge_boxes(boxes.to(device=maps.device, dtype=torch.float64), enlarge, (height, width))
    integral = integral_image(maps)  # float64
    inside = box_sum(integral, region.unsqueeze(1)).squeeze(1)  # (B, K)
    total = integral[..., -1, -1]  # (B, K)
    outside = (total - inside).clamp(min=_OUTSIDE_FLOOR * height * width)
    return inside.clamp(min=0.0) / outside


def _normalized_or(ratios: torch.Tensor, fallback: torch.Tensor) -> torch.Tensor:
    """Rows of ``ratios`` (B, K) normalised to sum 1; rows that sum to 0 take ``fallback`` (B, K)."""
    total = ratios.sum(dim=-1, keepdim=True)
    return torch.where(total > 0, ratios / total.clamp(min=1e-300), fallback)


def saliency_ratio_weights(maps: torch.Tensor, boxes: torch.Tensor, enlarge: float = 1.5) -> torch.Tensor:
    """Fusion weights from the saliency ratio of each map about the previous box (eqs. 10, 11).

    ``SR_k = sum_{p in X~} f_k(p) / sum_{p not in X~} f_k(p)``, ``X~`` the box enlarged by ``enlarge`` about its
    centre and clipped to the frame (continuous box: partial pixels count by their covered area, from integral
    images), ``w_k = SR_k / sum_j SR_j``. Guards: the outside sum is floored at ``1e-6 H W``, so a map with no
    saliency outside ``X~`` gets a large finite ratio (and nearly all the weight); an all-zero map has
    ``SR = 0`` (weight 0); a frame where every ``SR`` is 0 gets uniform weights ``1 / K``.

    Args:
        maps: ``(B, K, H, W)`` non-negative feature maps (each in [0, 1]).
        boxes: ``(B, 4)`` previous boxes ``X_{t-1}`` as ``(x, y, w, h)`` pixels, 0-based, finite.
        enlarge: scale of ``X~`` over the box, > 0.

    Returns:
        ``(B, K)`` weights >= 0 summing to 1 per frame, in ``maps``' dtype and device; differentiable in ``maps``.

    Example:
        >>> maps = torch.zeros(1, 2, 10, 10); maps[0, 0, 3:5, 3:5] = 1.0; maps[0, 1] = 1.0
        >>> saliency_ratio_weights(maps, torch.tensor([[3.0, 3.0, 2.0, 2.0]]), enlarge=1.0)  # SR: 4 / 1e-4, 4 / 96
        tensor([[1.0000e+00, 1.0417e-06]])
    """
    check_field(maps, "maps")
    boxes = _check_boxes(boxes, maps.shape[0])
    ratios = _saliency_ratios(maps, boxes, enlarge)
    uniform = torch.full_like(ratios, 1.0 / max(ratios.shape[1], 1))
    return _normalized_or(ratios, uniform).to(maps.dtype)


def adaptive_fuse(
    maps: torch.Tensor,
    boxes: torch.Tensor | None,
    enlarge: float = 1.5,
    fixed_weights: torch.Tensor | Sequence[float] | None = None,
) -> tuple[torch.Tensor, torch.Tensor]:
    """The fused map ``F_t = sum_k w_tk f_tk`` with saliency-ratio weights (eqs. 10, 11), via :func:`fuse_maps`.

    Args:
        maps: ``(B, K, H, W)`` the selected feature maps, each in [0, 1].
        boxes: ``(B, 4)`` previous boxes ``X_{t-1}``; ``None`` (detection, the first frame) or a NaN row (no
            previous box for that frame) uses ``fixed_weights``.
        enlarge: scale of ``X~`` (see :func:`saliency_ratio_weights`).
        fixed_weights: ``(K,)`` or ``(B, K)`` non-negative weights for frames without a box and for frames
            where every saliency ratio is 0 (the paper: 0.3 / 0.45 / 0.25); ``None``: uniform.

    Returns:
        ``fused`` ``(B, 1, H, W)`` in [0, 1] and ``weights`` ``(B, K)`` (each row sums to 1), differentiable in
        ``maps``.

    Example:
        >>> maps = torch.rand(2, 3, 24, 32)
        >>> fused, weights = adaptive_fuse(maps, torch.tensor([[4.0, 4.0, 8.0, 8.0], [float("nan")] * 4]),
        ...                                fixed_weights=[0.3, 0.45, 0.25])
        >>> fused.shape, torch.allclose(weights[1], torch.tensor([0.3, 0.45, 0.25]))
        (torch.Size([2, 1, 24, 32]), True)
    """
    check_field(maps, "maps")
    batch, count = maps.shape[:2]
    if fixed_weights is None:
        fallback = maps.new_full((batch, count), 1.0 / max(count, 1), dtype=torch.float64)
    else:
        fallback = torch.as_tensor(fixed_weights, dtype=torch.float64, device=maps.device)
        if fallback.dim() == 1:
            fallback = fallback.expand(batch, -1)
        if fallback.shape != (batch, count):
            raise ValueError(f"fixed_weights: expected (K={count},) or (B={batch}, K), got {tuple(fallback.shape)}")
        if not torch.isfinite(fallback).all() or (fallback < 0).any() or (fallback.sum(-1) <= 0).any():
            got = fallback.tolist()
            raise ValueError(f"fixed_weights: expected non-negative weights with a positive sum, got {got}")
        fallback = fallback / fallback.sum(dim=-1, keepdim=True)
    if boxes is None:
        weights = fallback
    else:
        boxes = _check_boxes(boxes, batch, allow_nan=True).to(maps.device)
        known = torch.isfinite(boxes).all(dim=-1)
        safe = torch.where(known.unsqueeze(-1), boxes, torch.zeros_like(boxes))
        ratios = _saliency_ratios(maps, safe, enlarge)
        ratios = torch.where(known.unsqueeze(-1), ratios, torch.zeros_like(ratios))
        weights = _normalized_or(ratios, fallback)
    weights = weights.to(maps.dtype)
    return fuse_maps(maps, weights), weights
