"""The half spectra of the template's windows: torch's FFT, or two products with the DFT's matrices.

A correlation filter transforms every window it reads: on target_aware, seven a frame, each 39 channels on a
grid of about 35 x 41 cells. Such a grid's sides are whatever the target's aspect makes them, often prime
(41, 37), and there torch's CPU FFT (MKL's in the pip build) takes 5 to 7 times what it takes on a smooth side.
A DFT written as matrix products costs ``h w (h + w)`` multiply-adds a channel whatever the sides' factors, in
BLAS's kernels: on a 35 x 41 or 37 x 37 grid about a quarter of ``torch.fft.rfft2``'s time on one CPU thread,
on a smooth one (36 x 40) more than it (``benchmarks/spectra_speed.py``, docs/speed.md). Its values equal the
FFT's up to float rounding (about 2e-7 of the largest coefficient in float32, the FFT's 1e-7), so the filter
is the same filter; the tracks, which a rounding can move, are not the same (``template.transform``).

An FFT is fast on a side whose prime factors all have kernels of their own in FFT libraries (2 to 13, as in
MKL, FFTW and pocketfft); a side with a larger prime factor falls to Rader's or Bluestein's algorithm, or to a
direct sum. Each side of the 2-D transform is a 1-D transform of its own, so each can be made either way:

* :func:`dft_rfft2`: ``torch.fft.rfft2`` over the last two dims, by the matrices; :func:`dft_irfft2_shifted`:
  the response's inverse, ``irfft2`` then ``fftshift`` (both differentiable, any device, float32 or float64);
* :func:`by_side_rfft2`, :func:`by_side_irfft2_shifted`: each side by the FFT where :func:`fft_friendly`, by
  the DFT's matrix where not; on a grid whose two sides are friendly they are torch's ``rfft2`` and
  ``irfft2`` themselves, so the values are the FFT's bit for bit;
* :data:`TRANSFORMS`: the registry of ``template.transform``'s names, each a :class:`Transform` pair.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import NamedTuple

import torch

from saltorch.saliency.features.utils import cached_tensors

__all__ = ["FFT_RADICES", "TRANSFORMS", "Transform", "by_side_irfft2_shifted", "by_side_rfft2", "dft_irfft2_shifted",
           "dft_rfft2", "factors_into", "fft_friendly"]

FFT_RADICES = (2, 3, 5, 7, 11, 13)  # the primes FFT libraries have kernels of their own for


def _angles(first: torch.Tensor, second: torch.Tensor, side: int) -> torch.Tensor:
    """``2 pi j k / side`` ``(len(first), len(second))`` in float64 for the integers ``j`` of ``first`` and ``k``
    of ``second``, ``j k`` taken modulo ``side`` first (exact integers: cos and sin are evaluated on [0, 2 pi))."""
    return ((first[:, None] * second) % side).to(torch.float64) * (2 * math.pi / side)


def factors_into(number: int, primes: tuple[int, ...]) -> bool:
    """Whether ``number`` (>= 1) is a product of ``primes`` alone (1: the empty product)."""
    for prime in primes:
        while number % prime == 0:
            number //= prime
    return number == 1


def fft_friendly(side: int) -> bool:
    """Whether ``side`` (>= 1) is a product of :data:`FFT_RADICES` alone: a length an FFT is fast on.

    Example:
        >>> [n for n in range(30, 40) if not fft_friendly(n)]  # 31, 37 prime; 34 = 2 x 17, 38 = 2 x 19
        [31, 34, 37, 38]
    """
    return factors_into(side, FFT_RADICES)


# the matrices are made in float64 and rounded once to the dtype; a window's grid is the same every frame, so
# each is built once
@cached_tensors(maxsize=16)
def _row_matrix(width: int, device: torch.device, dtype: torch.dtype) -> torch.Tensor:
    """The rows' real DFT ``(w, 2 (w // 2 + 1))`` real: each frequency's cosine and minus sine side by side (the
    product's pairs read as complex numbers)."""
    angles = _angles(torch.arange(width), torch.arange(width // 2 + 1), width)
    return torch.stack([torch.cos(angles), -torch.sin(angles)], dim=-1).reshape(width, -1).to(device, dtype)


@cached_tensors(maxsize=16)
def _column_matrix(height: int, device: torch.device, dtype: torch.dtype) -> torch.Tensor:
    """The columns' complex DFT ``(h, h)``, of ``dtype``'s complex type."""
    angles = _angles(torch.arange(height), torch.arange(height), height)
    return torch.polar(torch.ones_like(angles), -angles).to(device, dtype.to_complex())


@cached_tensors(maxsize=16)
def _inverse_column_matrix(height: int, device: torch.device, dtype: torch.dtype) -> torch.Tensor:
    """The columns' inverse DFT ``(h, h)`` complex, its ``1 / h`` in it and the output's rows in ``fftshift``'s
    order."""
    shifted = (torch.arange(height) - height // 2) % height  # output row i holds the inverse's row shifted[i]
    angles = _angles(shifted, torch.arange(height), height)
    return torch.polar(torch.full_like(angles, 1.0 / height), angles).to(device, dtype.to_complex())


@cached_tensors(maxsize=16)
def _inverse_row_matrix(width: int, device: torch.device, dtype: torch.dtype) -> torch.Tensor:
    """The rows' inverse real DFT ``(2 (w // 2 + 1), w)`` real: the ``1 / w`` and the half spectrum's weights in
    it (1 at frequency 0 and, for an even side, at w / 2, where the imaginary part is ignored, as ``irfft``
    does; 2 elsewhere), the output's columns in ``fftshift``'s order."""
    half = width // 2 + 1
    angles = _angles(torch.arange(half), (torch.arange(width) - width // 2) % width, width)
    weights = torch.full((half, 1), 2.0 / width, dtype=torch.float64)
    weights[0] = 1.0 / width
    if width % 2 == 0:
        weights[-1] = 1.0 / width
    rows = torch.stack([weights * torch.cos(angles), -weights * torch.sin(angles)], dim=1).reshape(2 * half, width)
    return rows.to(device, dtype)


def _rows_by_matrix(x: torch.Tensor) -> torch.Tensor:
    width = x.shape[-1]
    return torch.view_as_complex((x @ _row_matrix(width, x.device, x.dtype)).unflatten(-1, (width // 2 + 1, 2)))


def _columns_by_matrix(spectra: torch.Tensor) -> torch.Tensor:
    return _column_matrix(spectra.shape[-2], spectra.device, spectra.real.dtype) @ spectra


def _inverse_columns_by_matrix(spectrum: torch.Tensor) -> torch.Tensor:
    return _inverse_column_matrix(spectrum.shape[-2], spectrum.device, spectrum.real.dtype) @ spectrum


def _inverse_rows_by_matrix(spectra: torch.Tensor, width: int) -> torch.Tensor:
    return torch.view_as_real(spectra).flatten(-2) @ _inverse_row_matrix(width, spectra.device, spectra.real.dtype)


def _check_real(x: torch.Tensor) -> None:
    if x.dim() < 2 or x.is_complex() or not x.is_floating_point():
        raise ValueError(f"x: expected a real floating tensor (..., h, w), got {x.dtype} of shape {tuple(x.shape)}")


def _check_half_spectrum(spectrum: torch.Tensor, size: tuple[int, int]) -> None:
    height, width = size
    if not spectrum.is_complex() or spectrum.dim() < 2 or spectrum.shape[-2:] != (height, width // 2 + 1):
        raise ValueError(f"spectrum: expected complex (..., {height}, {width // 2 + 1}) for size {tuple(size)}, got "
                         f"{spectrum.dtype} of shape {tuple(spectrum.shape)}")


def dft_rfft2(x: torch.Tensor) -> torch.Tensor:
    """The half spectrum of ``x`` ``(..., h, w)`` real: ``(..., h, w // 2 + 1)`` complex, ``torch.fft.rfft2(x)``
    up to rounding, as two matrix products (each row's real DFT, then each column's complex one).

    Example:
        >>> x = torch.randn(2, 3, 7, 11, dtype=torch.float64)
        >>> torch.allclose(dft_rfft2(x), torch.fft.rfft2(x), atol=1e-12)
        True
    """
    _check_real(x)
    return _columns_by_matrix(_rows_by_matrix(x))


def dft_irfft2_shifted(spectrum: torch.Tensor, size: tuple[int, int]) -> torch.Tensor:
    """The real signal ``(..., h, w)`` of the half spectrum ``spectrum`` ``(..., h, w // 2 + 1)``, its zero
    index moved to the middle: ``torch.fft.fftshift(torch.fft.irfft2(spectrum, s=size), dim=(-2, -1))`` up to
    rounding, as two matrix products (the shift folded into the matrices).

    Example:
        >>> x = torch.randn(2, 7, 10, dtype=torch.float64)
        >>> torch.allclose(dft_irfft2_shifted(torch.fft.rfft2(x), (7, 10)), torch.fft.fftshift(x, dim=(-2, -1)))
        True
    """
    _check_half_spectrum(spectrum, size)
    return _inverse_rows_by_matrix(_inverse_columns_by_matrix(spectrum), size[1])


def by_side_rfft2(x: torch.Tensor) -> torch.Tensor:
    """:func:`dft_rfft2`'s half spectrum ``(..., h, w // 2 + 1)`` of ``x`` ``(..., h, w)`` real, each side
    transformed by the FFT where it is :func:`fft_friendly` and by the DFT's matrix where not; on a grid
    whose two sides are friendly, ``torch.fft.rfft2(x)`` itself.

    Example:
        >>> x = torch.randn(2, 3, 37, 30, dtype=torch.float64)  # the columns (37) by the matrix, the rows by FFT
        >>> torch.allclose(by_side_rfft2(x), torch.fft.rfft2(x), atol=1e-12)
        True
    """
    _check_real(x)
    columns_by_fft, rows_by_fft = (fft_friendly(side) for side in x.shape[-2:])
    if columns_by_fft and rows_by_fft:
        return torch.fft.rfft2(x)
    rows = torch.fft.rfft(x, dim=-1) if rows_by_fft else _rows_by_matrix(x)
    return torch.fft.fft(rows, dim=-2) if columns_by_fft else _columns_by_matrix(rows)


def by_side_irfft2_shifted(spectrum: torch.Tensor, size: tuple[int, int]) -> torch.Tensor:
    """:func:`dft_irfft2_shifted`'s signal ``(..., h, w)`` of the half spectrum ``spectrum``, each side by the
    FFT or the matrix as in :func:`by_side_rfft2` (on a grid whose two sides are friendly, ``irfft2`` and
    ``fftshift`` themselves).

    Example:
        >>> x = torch.randn(2, 30, 37, dtype=torch.float64)
        >>> torch.allclose(by_side_irfft2_shifted(torch.fft.rfft2(x), (30, 37)), torch.fft.fftshift(x, dim=(-2, -1)))
        True
    """
    _check_half_spectrum(spectrum, size)
    width = size[1]
    columns_by_fft, rows_by_fft = (fft_friendly(side) for side in size)
    if columns_by_fft and rows_by_fft:
        return _fft_irfft2_shifted(spectrum, size)
    if columns_by_fft:
        rows = torch.fft.fftshift(torch.fft.ifft(spectrum, dim=-2), dim=-2)
    else:
        rows = _inverse_columns_by_matrix(spectrum)
    if rows_by_fft:
        return torch.fft.fftshift(torch.fft.irfft(rows, n=width, dim=-1), dim=-1)
    return _inverse_rows_by_matrix(rows, width)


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
    "by_side": Transform(by_side_rfft2, by_side_irfft2_shifted),
}
"""``template.transform``: how the windowed features' half spectra and the responses are made."""
