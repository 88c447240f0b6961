"""The half spectra of the template's windows: torch's FFT, or two products with the DFT's matrices.

A correlation filter transforms every window it reads: on target_aware, seven a frame, each 39 channels on a
grid of about 35 x 41 cells. Such a grid's sides are whatever the target's aspect makes them, often prime
(41, 37), and there torch's CPU FFT (MKL's in the pip build) takes 5 to 7 times what it takes on a smooth side.
A DFT written as matrix products costs ``h w (h + w)`` multiply-adds a channel whatever the sides' factors, in
BLAS's kernels: on a 35 x 41 or 37 x 37 grid about a quarter of ``torch.fft.rfft2``'s time on one CPU thread,
on a smooth one (36 x 40) more than it (``benchmarks/spectra_speed.py``, docs/speed.md). Its values equal the
FFT's up to float rounding (about 2e-7 of the largest coefficient in float32, the FFT's 1e-7), so the filter
is the same filter; the tracks, which a rounding can move, are not the same (``template.transform``).

* :func:`dft_rfft2`: ``torch.fft.rfft2`` over the last two dims, by the matrices; :func:`dft_irfft2_shifted`:
  the response's inverse, ``irfft2`` then ``fftshift`` (both differentiable, any device, float32 or float64);
* :data:`TRANSFORMS`: the registry of ``template.transform``'s names, each a :class:`Transform` pair.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import NamedTuple

import torch

from saltorch.saliency.features.utils import cached_tensors

__all__ = ["TRANSFORMS", "Transform", "dft_irfft2_shifted", "dft_rfft2"]


def _angles(first: torch.Tensor, second: torch.Tensor, side: int) -> torch.Tensor:
    """``2 pi j k / side`` ``(len(first), len(second))`` in float64 for the integers ``j`` of ``first`` and ``k``
    of ``second``, ``j k`` taken modulo ``side`` first (exact integers: cos and sin are evaluated on [0, 2 pi))."""
    return ((first[:, None] * second) % side).to(torch.float64) * (2 * math.pi / side)


@cached_tensors(maxsize=16)
def _dft_matrices(height: int, width: int, device: torch.device, dtype: torch.dtype) -> tuple[torch.Tensor, torch.Tensor]:
    """The row transform ``(w, 2 (w // 2 + 1))`` real, each frequency's cosine and minus sine side by side (the
    product's pairs read as complex numbers), and the column transform ``(h, h)`` complex; made in float64 and
    rounded once to ``dtype``. A window's grid is the same every frame: they are built once."""
    half = width // 2 + 1
    row_angles = _angles(torch.arange(width), torch.arange(half), width)
    rows = torch.stack([torch.cos(row_angles), -torch.sin(row_angles)], dim=-1).reshape(width, 2 * half)
    column_angles = _angles(torch.arange(height), torch.arange(height), height)
    columns = torch.polar(torch.ones_like(column_angles), -column_angles)
    return rows.to(device, dtype), columns.to(device, dtype.to_complex())


def dft_rfft2(x: torch.Tensor) -> torch.Tensor:
    """The half spectrum of ``x`` ``(..., h, w)`` real: ``(..., h, w // 2 + 1)`` complex, ``torch.fft.rfft2(x)``
    up to rounding, as two matrix products (each row's real DFT, then each column's complex one).

    Example:
        >>> x = torch.randn(2, 3, 7, 11, dtype=torch.float64)
        >>> torch.allclose(dft_rfft2(x), torch.fft.rfft2(x), atol=1e-12)
        True
    """
    if x.dim() < 2 or x.is_complex() or not x.is_floating_point():
        raise ValueError(f"x: expected a real floating tensor (..., h, w), got {x.dtype} of shape {tuple(x.shape)}")
    height, width = x.shape[-2:]
    rows, columns = _dft_matrices(height, width, x.device, x.dtype)
    row_spectra = torch.view_as_complex((x @ rows).unflatten(-1, (width // 2 + 1, 2)))
    return columns @ row_spectra


@cached_tensors(maxsize=16)
def _inverse_matrices(height: int, width: int, device: torch.device, dtype: torch.dtype) -> tuple[torch.Tensor, torch.Tensor]:
    """:func:`dft_irfft2_shifted`'s column transform ``(h, h)`` complex and row transform ``(2 (w // 2 + 1), w)``
    real, the inverse DFT's ``1 / (h w)`` and the half spectrum's weights (1 at frequency 0 and, for an even
    side, at w / 2, where the imaginary part is ignored, as ``irfft`` does; 2 elsewhere) in them, and the
    output's rows and columns in ``fftshift``'s order."""
    half = width // 2 + 1
    shifted_rows = (torch.arange(height) - height // 2) % height  # output row i holds the inverse's row shifted_rows[i]
    column_angles = _angles(shifted_rows, torch.arange(height), height)
    columns = torch.polar(torch.full_like(column_angles, 1.0 / height), column_angles)
    row_angles = _angles(torch.arange(half), (torch.arange(width) - width // 2) % width, width)
    weights = torch.full((half, 1), 2.0 / width, dtype=torch.float64)
    weights[0] = 1.0 / width
    if width % 2 == 0:
        weights[-1] = 1.0 / width
    rows = torch.stack([weights * torch.cos(row_angles), -weights * torch.sin(row_angles)], dim=1).reshape(2 * half, width)
    return columns.to(device, dtype.to_complex()), rows.to(device, dtype)


def dft_irfft2_shifted(spectrum: torch.Tensor, size: tuple[int, int]) -> torch.Tensor:
    """The real signal ``(..., h, w)`` of the half spectrum ``spectrum`` ``(..., h, w // 2 + 1)``, its zero
    index moved to the middle: ``torch.fft.fftshift(torch.fft.irfft2(spectrum, s=size), dim=(-2, -1))`` up to
    rounding, as two matrix products (the shift folded into the matrices).

    Example:
        >>> x = torch.randn(2, 7, 10, dtype=torch.float64)
        >>> torch.allclose(dft_irfft2_shifted(torch.fft.rfft2(x), (7, 10)), torch.fft.fftshift(x, dim=(-2, -1)))
        True
    """
    height, width = size
    if not spectrum.is_complex() or spectrum.dim() < 2 or spectrum.shape[-2:] != (height, width // 2 + 1):
        raise ValueError(f"spectrum: expected complex (..., {height}, {width // 2 + 1}) for size {tuple(size)}, got "
                         f"{spectrum.dtype} of shape {tuple(spectrum.shape)}")
    columns, rows = _inverse_matrices(height, width, spectrum.device, spectrum.real.dtype)
    return torch.view_as_real(columns @ spectrum).flatten(-2) @ rows


def _fft_irfft2_shifted(spectrum: torch.Tensor, size: tuple[int, int]) -> torch.Tensor:
    return torch.fft.fftshift(torch.fft.irfft2(spectrum, s=size), dim=(-2, -1))


class Transform(NamedTuple):
    """A way to make the spectra: ``forward`` ``x (..., h, w) real -> (..., h, w // 2 + 1) complex``, the half
    spectrum; ``inverse_shifted`` ``(spectrum, (h, w)) -> (..., h, w)`` real, zero displacement at ``(h // 2, w
    // 2)`` (a response)."""

    forward: Callable[[torch.Tensor], torch.Tensor]
    inverse_shifted: Callable[[torch.Tensor, tuple[int, int]], torch.Tensor]


TRANSFORMS = {
    "fft": Transform(torch.fft.rfft2, _fft_irfft2_shifted),
    "matrix": Transform(dft_rfft2, dft_irfft2_shifted),
}
"""``template.transform``: how the windowed features' half spectra and the responses are made."""
