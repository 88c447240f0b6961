"""Helpers every feature operator shares: input checks, per-frame min-max normalisation, the working size."""

from __future__ import annotations

import functools
import inspect
import math
from collections.abc import Callable
from typing import Any, ClassVar

import torch
import torch.nn.functional as F
from torch import nn

__all__ = ["FeatureModule", "cached_tensors", "check_field", "min_max_normalize", "shrink_to_side", "working_size"]


def cached_tensors(maxsize: int) -> Callable[[Callable], Callable]:
    """:func:`functools.lru_cache` for a function that builds tensors kept across calls (masks, index tables),
    the tensors built outside :func:`torch.inference_mode`. The tracker steps in inference mode; a tensor
    first built there would be an inference tensor, which a later differentiable caller (the learnable
    tracker, a training loop) could not save for backward, nor anyone update in place."""

    def decorate(function: Callable) -> Callable:
        @functools.lru_cache(maxsize=maxsize)
        @functools.wraps(function)
        def built(*args, **kwargs):
            with torch.inference_mode(False):
                return function(*args, **kwargs)

        return built

    return decorate


def check_field(field: torch.Tensor, name: str = "field", values: bool = True) -> None:
    """Raise a ValueError unless ``field`` is a floating ``(B, C, H, W)`` tensor with finite values (``values``
    False: whatever its values, for a field whose shape alone is read, such as frames whose bins are given)."""
    if not isinstance(field, torch.Tensor):
        raise ValueError(f"{name}: expected a tensor (B, C, H, W), got {type(field).__name__}")
    if field.dim() != 4:
        raise ValueError(f"{name}: expected shape (B, C, H, W), got {tuple(field.shape)}")
    if not field.is_floating_point():
        raise ValueError(f"{name}: expected a floating dtype, got {field.dtype}")
    # a sum is NaN or inf when any value is (faster than isfinite().all(), which allocates a mask; read as a
    # Python number, one op a call: the tracker checks a dozen fields a frame); only a sum overflowing float32
    # on huge finite values would be a false alarm
    if values and field.numel() and not math.isfinite(field.detach().sum()):
        raise ValueError(f"{name}: contains NaN or inf")


def min_max_normalize(maps: torch.Tensor, eps: float = 1e-12) -> torch.Tensor:
    """Scale each frame's map to [0, 1] by its own minimum and maximum.

    A flat map (max - min <= eps) becomes all zeros rather than NaN: nothing in it is salient.

    Args:
        maps: ``(B, C, H, W)``; each (frame, channel) is normalised on its own.

    Returns:
        ``(B, C, H, W)`` in [0, 1], same dtype and device.

    Example:
        >>> min_max_normalize(torch.tensor([[[[2.0, 4.0, 6.0]]], [[[5.0, 5.0, 5.0]]]])).flatten(1).tolist()
        [[0.0, 0.5, 1.0], [0.0, 0.0, 0.0]]
    """
    flat = maps.flatten(2)
    low = flat.min(dim=-1, keepdim=True).values
    span = flat.max(dim=-1, keepdim=True).values - low
    scaled = (flat - low) / span.clamp(min=eps)
    return torch.where(span > eps, scaled, torch.zeros_like(scaled)).view_as(maps)


def working_size(height: int, width: int, working_side: int | None) -> tuple[int, int]:
    """``(h, w)`` of a ``height x width`` field shrunk so its long side is at most ``working_side`` (never
    enlarged: that adds cost and no information; ``None`` keeps the size)."""
    if working_side is None or max(height, width) <= working_side:
        return height, width
    scale = working_side / max(height, width)
    return max(1, round(height * scale)), max(1, round(width * scale))


def shrink_to_side(field: torch.Tensor, working_side: int | None) -> torch.Tensor:
    """``(B, C, H, W)`` area-averaged to :func:`working_size`; differentiable.

    An integer factor goes through ``avg_pool2d``: bit-identical to area interpolation there, and faster on
    the CPU.
    """
    height, width = field.shape[-2:]
    size = working_size(height, width, working_side)
    if size == (height, width):
        return field
    factor = height // size[0]
    if size[0] * factor == height and size[1] * factor == width:
        return F.avg_pool2d(field, factor)
    return F.interpolate(field, size=size, mode="area")


class FeatureModule(nn.Module):
    """Module form of a feature function: ``Module(**settings)(*inputs)`` is ``function(*inputs, **settings)``.

    A subclass names the function and how many leading positional inputs ``forward`` takes; every other
    parameter of the function is a setting, given by keyword, with the function's own default when left out,
    so a default is written once, in the function. A setting the function does not take, or a required one
    left out, is a ``TypeError`` at construction. ``inspect.signature`` of the subclass lists the settings.

    Example:
        >>> def scale(field, factor=2.0, offset=0.0):
        ...     return field * factor + offset
        >>> class Scale(FeatureModule):
        ...     function = staticmethod(scale)
        ...     inputs = 1
        >>> Scale(offset=1.0)(torch.tensor([1.0, 2.0]))
        tensor([3., 5.])
        >>> Scale(offset=1.0)
        Scale(offset=1.0)
        >>> Scale(factr=3.0)
        Traceback (most recent call last):
        ...
        TypeError: Scale: got an unexpected keyword argument 'factr'
    """

    function: ClassVar[Callable[..., Any]]
    inputs: ClassVar[int] = 1

    def __init_subclass__(cls, **kwargs: Any) -> None:
        super().__init_subclass__(**kwargs)
        parameters = list(inspect.signature(cls.function).parameters.values())[cls.inputs :]
        cls.__signature__ = inspect.Signature(
            [
                parameter if parameter.kind is parameter.VAR_KEYWORD else parameter.replace(kind=parameter.KEYWORD_ONLY)
                for parameter in parameters
                if parameter.kind is not parameter.VAR_POSITIONAL
            ]
        )

    def __init__(self, **settings: Any) -> None:
        super().__init__()
        try:
            self.__signature__.bind(**settings)
        except TypeError as error:
            raise TypeError(f"{type(self).__name__}: {error}") from None
        self.settings = settings

    def forward(self, *inputs: Any) -> Any:
        if len(inputs) != self.inputs:
            raise TypeError(f"{type(self).__name__}: expected {self.inputs} input(s), got {len(inputs)}")
        return type(self).function(*inputs, **self.settings)

    def extra_repr(self) -> str:
        return ", ".join(f"{name}={value!r}" for name, value in self.settings.items())
