"""Template term: a correlation filter learnt online on the target's window, beyond the paper.

Bottom-up saliency and a colour model both say *what kind* of pixels the target has; neither says *where* its
structure is. Every tracker at CSRT's level in the literature adds a target-specific template, most often a
discriminative correlation filter (DCF: MOSSE, Bolme et al. 2010; the multi-channel form of DSST and Staple,
Danelljan et al. 2014, Bertinetto et al. 2016). This module is that filter, written with torch FFTs (or the DFT's
matrices, ``template.transform``: :mod:`saltorch.tracking.spectra`):

* :func:`gradient_histogram_features`: HOG-like cell features (unsigned orientation histograms of the
  gradient, ``orientations`` bins with linear interpolation, cell sums normalised by the energy of the 2x2
  block around each cell and truncated at 0.2, as Dalal and Triggs; plus the cell's mean intensity);
* :func:`felzenszwalb_features`: Felzenszwalb's HOG (fHOG) as Staple uses it, contrast-sensitive and
  -insensitive histograms normalised by the four blocks around each cell, plus the grey level;
  :func:`felzenszwalb_color_name_features`: fHOG and the cells' Colour Names, as CSR-DCF and ECO-HC
  (``template.features``, :data:`CELL_FEATURES`);
* :func:`smooth_size`: the FFT-fast cell-grid side (``template.smooth_grid``);
* :func:`crop_windows`: windows of a frame resampled to the template's size (bilinear, border replicated);
* :func:`learn_filter` / :func:`filter_response`: the closed-form multi-channel DCF
  ``conj(H_c) = Y conj(X_c) / (sum_c |X_c|^2 + lambda)`` and its response ``sum_c conj(H_c) Z_c``, kept as
  numerator and denominator so that an update is a running mean of both (Staple's);
* :func:`constrained_filter`, :func:`reliability_mask`, :func:`channel_reliability`: CSR-DCF's filter
  (Lukezic et al. 2017), each channel's learnt by ADMM on the window's reliable cells alone (``template.
  reliability``: the box's, or the object's own map in the window segmented by the CRF of section 6), its
  channels weighted by how well each was learnt (``template.channel_weights``);
* :func:`average_peak_correlation_energy` (LMCF's APCE): how much the response is one sharp peak (MOSSE's
  absolute PSR threshold was tried first: on HOG cells of real targets the PSR sits near it);
  :class:`CorrelationTemplate` judges a frame confident by LMCF's rule
  (peak and APCE at least ``peak_ratio`` and ``apce_ratio`` of their means over the confident frames);
* :class:`TemplateResponse` + :func:`sample_response`: the response placed in frame pixels and read at each
  particle's centre (the fourth term of the particle score, ``likelihood.template_gain``);
  :func:`peak_proposals`: particles drawn about its peak (``template.proposals``);
* :class:`CorrelationTemplate`: one object's filter (the ``template`` config section): fit, respond,
  search over scales (SAMF's search of the translation filter over a scale pool) and update.

Shapes: frames ``(B, 3, H, W)`` RGB in [0, 1]; centres ``(B, 2)`` and window sizes ``(B, 2)`` in pixels
``(x, y)``; features ``(B, C, h, w)`` on the template's cell grid; a filter is a pair of half spectra
(``rfft2``: the features are real) ``(B, C, h, w // 2 + 1)`` complex and ``(B, 1, h, w // 2 + 1)`` real.
Everything is batched over frames (or over scales and candidates) and differentiable in the features.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable
from typing import NamedTuple

import torch
import torch.nn.functional as F
from kornia.color import rgb_to_grayscale

from saltorch.config import TemplateConfig, check_section
from saltorch.saliency.detection import crf_min_cut
from saltorch.saliency.features.utils import cached_tensors
from saltorch.tracking.color_names import color_name_cells
from saltorch.tracking.cores import in_parts
from saltorch.tracking.spectra import TRANSFORMS, factors_into

__all__ = [
    "CELL_FEATURES",
    "CorrelationTemplate",
    "TemplateResponse",
    "crop_windows",
    "filter_response",
    "gaussian_label",
    "average_peak_correlation_energy",
    "box_cells",
    "channel_reliability",
    "constrained_filter",
    "location_prior",
    "reliability_mask",
    "felzenszwalb_color_name_features",
    "felzenszwalb_features",
    "gradient_histogram_features",
    "learn_filter",
    "move_to_modes",
    "parabola_vertex",
    "peak_proposals",
    "sample_response",
    "smooth_size",
]

HOG_TRUNCATION = 0.2  # Dalal and Triggs' clipping of the normalised histogram
FHOG_EPSILON = 1e-6  # keeps a flat block's normalisation finite
SMOOTH_PRIMES = (2, 3, 5)  # smooth_size's sides: 2^a 3^b 5^c


def gradient_histogram_features(patches: torch.Tensor, cell: int = 4, orientations: int = 9) -> torch.Tensor:
    """HOG-like features of ``patches`` ``(B, 3, h * cell, w * cell)`` RGB (or ``(B, 1, ...)`` grey) in [0, 1]:
    ``(B, orientations + 1, h, w)``, the per-cell unsigned orientation histograms (block-normalised, truncated at
    0.2) and the cell's mean intensity minus 0.5.

    Example:
        >>> stripes = torch.zeros(1, 3, 16, 16); stripes[..., :, ::4] = 1.0  # vertical lines: horizontal gradient
        >>> features = gradient_histogram_features(stripes, cell=4)
        >>> features.shape, int(features[0, :9].sum(dim=(1, 2)).argmax())  # the 0-degree bin holds the energy
        (torch.Size([1, 10, 4, 4]), 0)
    """
    gray, votes = _orientation_votes(patches, cell, orientations, math.pi)
    slots = votes.shape[1]
    cells = votes[:, 1 : orientations + 1] + votes[:, orientations + 1 : slots - 1]
    wrapped = torch.zeros_like(cells)  # slot 0 is bin -1 (the last bin), the last slot bin 0 again
    wrapped[:, -1] = votes[:, 0]
    wrapped[:, 0] = votes[:, -1]
    cells = cells + wrapped
    energy = (cells * cells).sum(dim=1, keepdim=True)
    block = F.avg_pool2d(F.pad(energy, (1, 1, 1, 1), mode="replicate"), 3, stride=1)  # the cells around each
    normalized = (cells / torch.sqrt(block * 9 + 1e-6)).clamp(max=HOG_TRUNCATION)
    return torch.cat([normalized, F.avg_pool2d(gray, cell) - 0.5], dim=1)


def felzenszwalb_features(patches: torch.Tensor, cell: int = 4, orientations: int = 9) -> torch.Tensor:
    """Felzenszwalb's HOG (fHOG, Felzenszwalb et al. 2010) as Staple and DSST use it, of ``patches`` ``(B, 3,
    h * cell, w * cell)`` RGB (or ``(B, 1, ...)`` grey) in [0, 1]: ``(B, 3 * orientations + 1, h, w)``.

    Each cell has a contrast-sensitive histogram over ``2 * orientations`` directions of the full circle and
    its contrast-insensitive fold (opposite directions summed). Both are normalised by each of the four 2x2
    blocks of cells the cell is in (the blocks' energy of the insensitive histograms), truncated at 0.2 and
    summed over the four with weight 0.5. Channels: the ``2 * orientations`` sensitive, the ``orientations``
    insensitive, then the cell's mean intensity minus 0.5 (Staple's 28 channels: fHOG's 27 without its four
    texture channels, and the grey level). The signed directions tell a dark-on-light edge from a light-on-dark
    one, which the unsigned histogram of :func:`gradient_histogram_features` cannot.

    Example:
        >>> rising = torch.zeros(1, 1, 16, 16); rising[..., 8:] = 1.0  # dark to light, left to right
        >>> falling = rising.flip(-1)  # light to dark
        >>> a, b = felzenszwalb_features(rising), felzenszwalb_features(falling)
        >>> a.shape, torch.equal(a[:, :18], b[:, :18]), torch.equal(a[:, 18:27], b[:, 18:27])
        (torch.Size([1, 28, 4, 4]), False, True)
    """
    gray, votes = _orientation_votes(patches, cell, 2 * orientations, 2 * math.pi)
    directions = 2 * orientations
    offset = _first_bin_slot(directions, 2 * math.pi)
    slot_bins = (torch.arange(votes.shape[1], device=votes.device) - offset).remainder(directions)
    signed = votes.new_zeros(votes.shape[0], directions, *votes.shape[2:]).index_add(1, slot_bins, votes)
    unsigned = signed[:, :orientations] + signed[:, orientations:]
    rows, columns = signed.shape[-2:]
    energy = (unsigned * unsigned).sum(dim=1, keepdim=True)
    # the energy of each 2x2 block of cells, the grid's border replicated: block (a, b) holds cells a-1..a, b-1..b
    blocks = 4 * F.avg_pool2d(F.pad(energy, (1, 1, 1, 1), mode="replicate"), 2, stride=1)
    histograms = torch.cat([signed, unsigned], dim=1)
    norms = torch.sqrt(blocks + FHOG_EPSILON)
    features = None
    for dy in (0, 1):
        for dx in (0, 1):
            normalized = (histograms / norms[..., dy : dy + rows, dx : dx + columns]).clamp_(max=HOG_TRUNCATION)
            features = normalized if features is None else features.add_(normalized)
    # the four normalisations' weight 0.5 applied once to their sum: a power of two, so the same values
    return torch.cat([features.mul_(0.5), F.avg_pool2d(gray, cell) - 0.5], dim=1)


def _first_bin_slot(bins: int, period: float) -> int:
    """The slot of bin 0 in :func:`_orientation_votes`' array: the lowest bin a pixel can vote for is -that."""
    return math.ceil(math.pi * bins / period + 0.5)


def _orientation_votes(patches: torch.Tensor, cell: int, bins: int, period: float) -> tuple[torch.Tensor, torch.Tensor]:
    """The grey levels ``(B, 1, H, W)`` of ``patches`` and each cell's orientation votes ``(B, slots, h, w)``:
    ``bins`` bins over ``period`` (pi: unsigned, 2 pi: signed), bin k centred at ``(k + 0.5) * period / bins``,
    each pixel voting its gradient magnitude for the two bin centres nearest its orientation, linearly.

    atan2 is in (-pi, pi]: instead of folding the orientation into one period pixel by pixel, bin ``b`` (any
    integer, possibly negative or past the last) is voted at slot ``b + _first_bin_slot(bins, period)``, folded
    onto the bins once per cell by the caller."""
    if patches.dim() != 4 or patches.shape[1] not in (1, 3):
        raise ValueError(f"patches: expected (B, 3, H, W) or (B, 1, H, W), got {tuple(patches.shape)}")
    if patches.shape[-1] % cell or patches.shape[-2] % cell:
        raise ValueError(f"patches: H and W must be multiples of cell = {cell}, got {tuple(patches.shape[-2:])}")
    batch, _, height, width = patches.shape
    rows, columns = height // cell, width // cell
    gray = rgb_to_grayscale(patches) if patches.shape[1] == 3 else patches
    padded = F.pad(gray, (1, 1, 1, 1), mode="replicate")[:, 0]  # central differences, the border replicated
    gx = (padded[:, 1:-1, 2:] - padded[:, 1:-1, :-2]) / 2
    gy = (padded[:, 2:, 1:-1] - padded[:, :-2, 1:-1]) / 2
    magnitude = torch.sqrt(gx * gx + gy * gy + 1e-12)
    position = torch.atan2(gy, gx) * (bins / period) - 0.5
    lower = torch.floor(position)
    upper_vote = magnitude * (position - lower)
    offset = _first_bin_slot(bins, period)
    slots = offset + math.floor(math.pi * bins / period - 0.5) + 2
    area = rows * columns
    first_slot = (lower.to(torch.int32) + offset) * area + _cell_index(batch, height, width, cell, slots,
                                                                     patches.device)
    votes = magnitude.new_zeros(batch * slots * area)
    votes = votes.index_add(0, first_slot.flatten(), (magnitude - upper_vote).flatten())
    votes = votes.index_add(0, (first_slot + area).flatten(), upper_vote.flatten())
    return gray, votes.view(batch, slots, rows, columns)


def smooth_size(length: float) -> int:
    """The integer ``2^a 3^b 5^c`` nearest ``length`` (> 0; the larger of two as near): a side FFTs are fast
    on (``template.smooth_grid``).

    Example:
        >>> [smooth_size(x) for x in (37.0, 37.5, 41.2, 7.0, 0.2)]  # 7: 6 and 8 as near
        [36, 36, 40, 8, 1]
    """
    if not length > 0:
        raise ValueError(f"length: expected > 0, got {length}")
    above = next(n for n in itertools.count(max(1, math.ceil(length))) if factors_into(n, SMOOTH_PRIMES))
    below = next((n for n in range(math.floor(length), 0, -1) if factors_into(n, SMOOTH_PRIMES)), None)
    return above if below is None or above - length <= length - below else below


def felzenszwalb_color_name_features(patches: torch.Tensor, cell: int = 4, orientations: int = 9) -> torch.Tensor:
    """fHOG of the grey level beside the cells' Colour Names, as CSR-DCF and ECO-HC combine them: ``patches``
    ``(B, 3, h * cell, w * cell)`` RGB in [0, 1] -> ``(B, 3 * orientations + 1 + 11, h, w)``: the 28 channels
    of :func:`felzenszwalb_features` on the grey patches, then
    :func:`~saltorch.tracking.color_names.color_name_cells` (11, centred)."""
    if patches.shape[1] != 3:
        raise ValueError(f"patches: expected RGB (B, 3, H, W) for the colour names, got {tuple(patches.shape)}")
    return torch.cat([felzenszwalb_features(rgb_to_grayscale(patches), cell, orientations),
                      color_name_cells(patches, cell)], dim=1)


felzenszwalb_color_name_features.reads_color = True  # the template crops its windows in colour for it

CELL_FEATURES = {
    "hog": gradient_histogram_features,
    "fhog": felzenszwalb_features,
    "fhog_cn": felzenszwalb_color_name_features,
}
"""The template's cell features (``template.features``): ``patches (B, C, H, W), cell -> (B, channels, h,
w)``; a function with ``reads_color = True`` gets RGB windows, the others grey ones."""


@cached_tensors(maxsize=32)
def _cell_index(batch: int, height: int, width: int, cell: int, slots: int, device: torch.device) -> torch.Tensor:
    """``(B, H, W)`` int32: each pixel's cell in the flattened ``(B, slots, rows, columns)`` vote array, at slot
    0 (the same for every patch of a shape: the template's windows keep theirs, so it is built once)."""
    rows, columns = height // cell, width // cell
    pixel_cell = ((torch.arange(height, device=device) // cell)[:, None] * columns
                  + (torch.arange(width, device=device) // cell)[None, :])
    offsets = torch.arange(batch, device=device)[:, None, None] * (slots * rows * columns)
    return (offsets + pixel_cell).to(torch.int32)


def crop_windows(frames: torch.Tensor, centers: torch.Tensor, sizes: torch.Tensor, out_size: tuple[int, int]) -> torch.Tensor:
    """Windows of ``frames`` ``(B, C, H, W)`` centred at ``centers`` ``(B, 2)`` with ``sizes`` ``(B, 2)`` (``(x,
    y)``, ``(w, h)`` pixels, a pixel ``(x, y)`` covering ``[x, x + 1)``) resampled bilinearly to ``out_size``
    ``(h, w)``: ``(B, C, h, w)``; outside the frame the border is replicated (as Staple pads its crops)."""
    _, _, height, width = frames.shape
    if centers.shape != (frames.shape[0], 2) or sizes.shape != (frames.shape[0], 2):
        raise ValueError(f"centers, sizes: expected ({frames.shape[0]}, 2), got {tuple(centers.shape)}, {tuple(sizes.shape)}")
    out_h, out_w = out_size
    dtype, device = frames.dtype, frames.device
    centers, sizes = centers.to(device, dtype), sizes.to(device, dtype)
    steps_x = (torch.arange(out_w, device=device, dtype=dtype) + 0.5) / out_w - 0.5  # (w,) in window widths
    steps_y = (torch.arange(out_h, device=device, dtype=dtype) + 0.5) / out_h - 0.5
    xs = (centers[:, :1] + steps_x[None] * sizes[:, :1]) / width * 2 - 1  # (B, w), align_corners=False
    ys = (centers[:, 1:] + steps_y[None] * sizes[:, 1:]) / height * 2 - 1
    grid = torch.stack(torch.broadcast_tensors(xs[:, None, :], ys[:, :, None]), dim=-1)  # (B, h, w, 2)
    return F.grid_sample(frames, grid, mode="bilinear", padding_mode="border", align_corners=False)


def gaussian_label(size: tuple[int, int], sigma: float, device=None, dtype=torch.float32) -> torch.Tensor:
    """The DCF's desired response ``(h, w)``: a Gaussian of ``sigma`` cells peaked at index ``(0, 0)`` and
    wrapped around (zero displacement at the origin of the circular correlation)."""
    height, width = size
    dy = torch.arange(height, device=device, dtype=dtype) - height // 2
    dx = torch.arange(width, device=device, dtype=dtype) - width // 2
    label = torch.exp(-0.5 * (dy[:, None] ** 2 + dx[None, :] ** 2) / sigma ** 2)
    return torch.fft.ifftshift(label)


def learn_filter(features: torch.Tensor, label_spectrum: torch.Tensor, window: torch.Tensor,
                 transform: str = "fft") -> tuple[torch.Tensor, torch.Tensor]:
    """The numerator ``Y conj(X_c)`` ``(B, C, h, w // 2 + 1)`` and denominator ``sum_c |X_c|^2`` ``(B, 1, h, w // 2
    + 1)`` of the multi-channel DCF learnt on ``features`` ``(B, C, h, w)`` (multiplied by the cosine ``window``
    ``(h, w)``) for the label's spectrum ``(h, w // 2 + 1)``. The spectra are half spectra (``rfft2``): the
    features are real, so the other half is their conjugate, and the FFTs cost half), made by ``transform``
    (a name of :data:`~saltorch.tracking.spectra.TRANSFORMS`)."""
    return _filter_of_spectrum(_windowed_spectrum(features, window, TRANSFORMS[transform].forward), label_spectrum)


def filter_response(numerator: torch.Tensor, denominator: torch.Tensor | None, features: torch.Tensor,
                    window: torch.Tensor, regularization: float, transform: str = "fft") -> torch.Tensor:
    """The filter's response on ``features`` ``(B, C, h, w)``: ``(B, 1, h, w)`` real, shifted so that zero
    displacement is at index ``(h // 2, w // 2)`` (the numerator and denominator broadcast over B; a
    denominator of None: the numerator is the filter itself, :func:`constrained_filter`'s; ``transform``: as
    in :func:`learn_filter`).

    Example:
        >>> x = torch.randn(1, 10, 16, 16); window = torch.ones(16, 16)
        >>> label = torch.fft.rfft2(gaussian_label((16, 16), 1.0))
        >>> numerator, denominator = learn_filter(x, label, window)
        >>> response = filter_response(numerator, denominator, x.roll((2, -3), dims=(2, 3)), window, 1e-3)
        >>> divmod(int(response.flatten().argmax()), 16)  # the pattern moved down 2, left 3: peak at (8+2, 8-3)
        (10, 5)
    """
    made = TRANSFORMS[transform]
    return _response_of_spectrum(numerator, denominator, _windowed_spectrum(features, window, made.forward),
                                 features.shape[-2:], regularization, made.inverse_shifted)


def _windowed_spectrum(features: torch.Tensor, window: torch.Tensor,
                       transform: Callable[[torch.Tensor], torch.Tensor]) -> torch.Tensor:
    return transform(features * window)


def _filter_of_spectrum(spectrum: torch.Tensor, label_spectrum: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    numerator = label_spectrum * spectrum.conj()
    denominator = (spectrum.real ** 2 + spectrum.imag ** 2).sum(dim=1, keepdim=True)
    return numerator, denominator


def _response_of_spectrum(numerator: torch.Tensor, denominator: torch.Tensor | None, spectrum: torch.Tensor,
                          size: tuple[int, int], regularization: float,
                          inverse_shifted: Callable[[torch.Tensor, tuple[int, int]], torch.Tensor]) -> torch.Tensor:
    """``denominator`` None: ``numerator`` is the filter itself (CSR-DCF's, its channel weights folded in)."""
    correlation = (numerator * spectrum).sum(dim=1, keepdim=True)
    if denominator is not None:
        correlation = correlation / (denominator + regularization)
    return inverse_shifted(correlation, size)


# CSR-DCF's ADMM, as OpenCV's TrackerCSRT runs it: the penalty mu starts at 5 and grows 3x a step up to 20, and
# the filter's ridge weight lambda is mu's first value / 100
ADMM_MU, ADMM_GROWTH, ADMM_MU_MAX = 5.0, 3.0, 20.0
ADMM_LAMBDA = ADMM_MU / 100
RELIABLE_AREA = 0.05  # CSR-DCF: a mask under this fraction of the box's cells is not trusted (the box instead)


def constrained_filter(spectrum: torch.Tensor, label_spectrum: torch.Tensor, mask: torch.Tensor,
                       iterations: int = 4) -> torch.Tensor:
    """CSR-DCF's constrained filter (Lukezic et al. 2017, eqs. 5-11): each channel's filter learnt on its own,
    ``min ||conj(H_c) X_c - Y||^2 + lambda ||h_c||^2`` with the spatial filter ``h_c`` zero outside ``mask``,
    by ``iterations`` ADMM steps from the masked closed-form solution.

    ``spectrum`` ``(B, C, h, w // 2 + 1)``: the windowed features' half spectra; ``label_spectrum`` ``(h, w //
    2 + 1)``; ``mask`` ``(B, 1, h, w)`` in {0, 1}, in the window's cells (the filter's support: the target
    sits in the middle of its window). Returns ``(B, C, h, w // 2 + 1)`` in :func:`learn_filter`'s convention:
    the response on features ``Z`` is ``irfft2(returned * Z)`` per channel, each channel's peak near 1 on its
    own training features. Differentiable.

    Example:
        >>> x = torch.randn(1, 4, 16, 16, generator=torch.Generator().manual_seed(0))
        >>> label = torch.fft.rfft2(gaussian_label((16, 16), 1.0))
        >>> mask = torch.zeros(1, 1, 16, 16); mask[..., 5:11, 5:11] = 1.0
        >>> conj_filter = constrained_filter(torch.fft.rfft2(x), label, mask)
        >>> outside = torch.fft.irfft2(conj_filter.conj(), s=(16, 16)) * (1 - mask)  # the spatial filter
        >>> float(outside.abs().max()) < 1e-6
        True
    """
    size = mask.shape[-2:]
    label_spectrum = label_spectrum.to(spectrum.dtype)
    correlation = spectrum * label_spectrum.conj()  # X conj(Y), OpenCV's Sxy
    energy = spectrum.real ** 2 + spectrum.imag ** 2
    mu = ADMM_MU
    held = torch.fft.rfft2(torch.fft.irfft2(correlation / (energy + ADMM_LAMBDA), s=size) * mask)
    multiplier = torch.zeros_like(held)
    for _ in range(iterations):
        free = (correlation + mu * held - multiplier) / (energy + mu)
        held = torch.fft.rfft2(torch.fft.irfft2(mu * free + multiplier, s=size) * mask / (ADMM_LAMBDA + mu))
        multiplier = multiplier + mu * (free - held)
        mu = min(ADMM_MU_MAX, ADMM_GROWTH * mu)
    return held.conj()


def channel_reliability(spectrum: torch.Tensor, conj_filter: torch.Tensor, size: tuple[int, int]) -> torch.Tensor:
    """CSR-DCF's learning reliability of each channel: the peak of the channel's own response on the features it
    was learnt on, ``spectrum`` and ``conj_filter`` ``(B, C, h, w // 2 + 1)`` of features ``size`` ``(h, w)``
    (a half spectrum does not say whether w is odd) -> ``(B, C)``, non-negative and summing to 1 over the
    channels (a channel that cannot tell the target's place scores low)."""
    peaks = torch.fft.irfft2(conj_filter * spectrum, s=size).flatten(2).max(dim=2).values.clamp(min=0)
    total = peaks.sum(dim=1, keepdim=True)
    uniform = torch.full_like(peaks, 1.0 / peaks.shape[1])
    return torch.where(total > 0, peaks / total.clamp(min=1e-12), uniform)


def _cell_offsets(cells: tuple[int, int], device, dtype) -> tuple[torch.Tensor, torch.Tensor]:
    """Each row's and column's centre ``(h,)``, ``(w,)`` from the middle of a grid of ``cells``, in cells."""
    rows, columns = cells
    return (torch.arange(rows, device=device, dtype=dtype) + 0.5 - rows / 2,
            torch.arange(columns, device=device, dtype=dtype) + 0.5 - columns / 2)


def box_cells(cells: tuple[int, int], box: tuple[float, float], device=None, dtype=torch.float32) -> torch.Tensor:
    """``(h, w)`` 1 on the cells whose centres lie in a box of ``box`` ``(w, h)`` cells centred in a grid of
    ``cells`` ``(h, w)`` (at least the middle cell), 0 elsewhere: the filter's support without a segmentation."""
    dy, dx = _cell_offsets(cells, device, dtype)
    inside = (dy.abs()[:, None] <= max(box[1] / 2, 0.5)) & (dx.abs()[None, :] <= max(box[0] / 2, 0.5))
    return inside.to(dtype)


def location_prior(cells: tuple[int, int], box: tuple[float, float], device=None, dtype=torch.float32) -> torch.Tensor:
    """CSR-DCF's prior of the target's place ``(h, w)`` on a grid of ``cells``: an Epanechnikov kernel of radius
    ``0.5 sqrt(2) s + 1`` about the middle, ``s`` the box's shorter side in cells (``box`` ``(w, h)``), scaled
    to a peak of 1 and clipped to [0.5, 0.9] (far cells are as likely target as not).

    Example:
        >>> prior = location_prior((9, 9), (4.0, 4.0))
        >>> round(float(prior[4, 4]), 2), round(float(prior[0, 0]), 2)
        (0.9, 0.5)
    """
    dy, dx = _cell_offsets(cells, device, dtype)
    radius = 0.5 * min(box) * math.sqrt(2) + 1
    kernel = (1 - (dy[:, None] ** 2 + dx[None, :] ** 2) / radius ** 2).clamp(min=0)
    return (kernel / kernel.max().clamp(min=1e-12)).clamp(0.5, 0.9)


def reliability_mask(probability: torch.Tensor, colours: torch.Tensor, prior: torch.Tensor, fallback: torch.Tensor,
                     smoothing: float = 1.0) -> torch.Tensor:
    """CSR-DCF's spatial reliability map from this project's own segmentation: each cell's ``probability`` of
    being the object ``(B, 1, h, w)`` in [0, 1] (the object's map in the window) combined with the
    :func:`location_prior` ``(h, w)`` (as two independent odds), labelled by the CRF of section 6
    (:func:`~saltorch.saliency.detection.crf_min_cut`, its contrast term on the cells' ``colours`` ``(B, 3, h,
    w)``, pairwise weight ``smoothing``; 0: the posterior over 0.5), the ``fallback`` ``(h, w)`` where under
    5 % of its area is labelled, then dilated by one cell (4-neighbours, as OpenCV's CSRT). ``(B, 1, h, w)``
    in {0, 1}; not differentiable.

    Example:
        >>> probability = torch.zeros(1, 1, 12, 12); probability[..., 3:9, 4:8] = 0.95  # the object's cells
        >>> prior = location_prior((12, 12), (4.0, 6.0)); fallback = box_cells((12, 12), (4.0, 6.0))
        >>> mask = reliability_mask(probability, probability.expand(-1, 3, -1, -1), prior, fallback)
        >>> int(mask.sum()), int(mask[0, 0, 3:9, 4:8].sum())  # the 24 cells and a one-cell rim (20)
        (44, 24)
    """
    prior = prior.to(probability)
    probability = probability.clamp(0, 1)
    odds = probability * prior
    posterior = odds / (odds + (1 - probability) * (1 - prior)).clamp(min=1e-12)
    if smoothing > 0:
        labelled = crf_min_cut(posterior, colours, weights=(1.0,), pairwise_weight=smoothing).to(probability)
    else:
        labelled = (posterior > 0.5).to(probability)
    fallback = fallback.to(probability)
    trusted = labelled.sum(dim=(1, 2, 3), keepdim=True) >= RELIABLE_AREA * fallback.sum()
    mask = torch.where(trusted, labelled, fallback.expand_as(labelled))
    vertical = F.max_pool2d(mask, (3, 1), stride=1, padding=(1, 0))
    horizontal = F.max_pool2d(mask, (1, 3), stride=1, padding=(0, 1))
    return torch.maximum(vertical, horizontal)


def average_peak_correlation_energy(response: torch.Tensor) -> torch.Tensor:
    """LMCF's APCE (Wang et al., CVPR 2017) of ``response`` ``(B, 1, h, w)``: ``|F_max - F_min|^2 /
    mean((F - F_min)^2)``, ``(B,)``: high for one sharp peak, low for a flat or many-peaked response (an
    occluded or missing target).

    Example:
        >>> flat = torch.rand(1, 1, 32, 32, generator=torch.Generator().manual_seed(0))
        >>> sharp = flat * 0.1; sharp[0, 0, 16, 16] = 1.0
        >>> bool(average_peak_correlation_energy(sharp) > 20 * average_peak_correlation_energy(flat))
        True
    """
    flat = response.flatten(1)
    low = flat.min(dim=1).values
    spread = (flat.max(dim=1).values - low) ** 2
    return spread / ((flat - low[:, None]) ** 2).mean(dim=1).clamp(min=1e-12)


class TemplateResponse(NamedTuple):
    """A filter response placed in frame pixels: ``map`` ``(B, 1, h, w)``, cell ``(i, j)`` centred at
    ``origin + (j, i) * step`` (``origin``, ``step``: ``(B, 2)`` pixels, ``(x, y)``); ``judged``: the response
    of the same window that LMCF's test reads where it is another filter's (``template.translation_frames:
    every``: the filter of the confident frames, ``map`` the translation filter's), else None."""

    map: torch.Tensor
    origin: torch.Tensor
    step: torch.Tensor
    judged: torch.Tensor | None = None

    def shifted(self, offset: torch.Tensor) -> TemplateResponse:
        """The same response in a frame crop whose corner is ``offset`` ``(2,)`` pixels."""
        return self._replace(origin=self.origin - offset.to(self.origin))


def sample_response(response: TemplateResponse, boxes: torch.Tensor) -> torch.Tensor:
    """The response at each box's centre, bilinear between cells and 0 outside the map: ``boxes`` ``(B, N, 4)``
    ``(x, y, w, h)`` -> ``(B, N)`` in the map's dtype (differentiable in the boxes and the map)."""
    values = response.map
    height, width = values.shape[-2:]
    centers = boxes[..., :2] + boxes[..., 2:] / 2
    cells = (centers - response.origin[:, None].to(centers)) / response.step[:, None].to(centers)  # (B, N, 2)
    size = torch.tensor([max(width - 1, 1), max(height - 1, 1)], dtype=cells.dtype, device=cells.device)
    grid = (cells / size * 2 - 1).to(values.dtype).unsqueeze(1)  # (B, 1, N, 2), align_corners=True
    return F.grid_sample(values, grid, mode="bilinear", padding_mode="zeros", align_corners=True)[:, 0, 0]


def peak_proposals(response: TemplateResponse, boxes: torch.Tensor, count: int, spread: float,
                   generator: torch.Generator | None = None) -> torch.Tensor:
    """Boxes about the response's peak (MCPF's particles about the correlation peak), each of ``boxes``' size:
    the first centred on the peak cell, the others moved from it by normal draws of ``spread`` x the box's
    width and height. ``response`` of ``B`` frames, ``boxes`` ``(B, 4)`` -> ``(B, count, 4)``.

    Example:
        >>> values = torch.zeros(1, 1, 5, 7); values[0, 0, 3, 2] = 1.0  # the peak: row 3, column 2
        >>> response = TemplateResponse(values, torch.tensor([[10.0, 20.0]]), torch.tensor([[4.0, 4.0]]))
        >>> peak_proposals(response, torch.tensor([[0.0, 0.0, 8.0, 6.0]]), 1, 0.1)  # centre (18, 32)
        tensor([[[14., 29.,  8.,  6.]]])
    """
    values = response.map
    if values.shape[0] != boxes.shape[0]:
        raise ValueError(f"boxes: expected one per response map ({values.shape[0]}), got {tuple(boxes.shape)}")
    width = values.shape[-1]
    peak = values.flatten(1).argmax(dim=1)
    cell = torch.stack([peak % width, peak // width], dim=-1).to(boxes)
    center = response.origin.to(boxes) + cell * response.step.to(boxes)  # (B, 2)
    sizes = boxes[:, 2:]
    offsets = torch.randn(boxes.shape[0], count, 2, generator=generator, dtype=boxes.dtype, device=boxes.device)
    offsets[:, 0] = 0.0
    centers = center[:, None] + offsets * spread * sizes[:, None]
    sizes = sizes[:, None].expand(-1, count, -1)
    return torch.cat([centers - sizes / 2, sizes], dim=-1)


def move_to_modes(response: TemplateResponse, particles: torch.Tensor, box: torch.Tensor,
                  reach: float) -> torch.Tensor:
    """MCPF's move (Zhang et al. 2017: particles moved by the correlation filter toward its modes before they
    are weighed, so that fewer suffice and runs vary less), on one response: each particle is shifted by whole
    cells from the cell nearest its centre to the highest cell within ``reach`` x ``box``'s mean side of it (a
    square of cells, at least one cell each way), so that its offset within the cell is kept; a particle whose
    centre is off the map stays. ``particles`` ``(B, N, 4)``, ``box`` ``(B, 4)`` -> ``(B, N, 4)``.

    Example:
        >>> values = torch.zeros(1, 1, 5, 5); values[0, 0, 2, 3] = 1.0  # the mode: column 3, row 2
        >>> response = TemplateResponse(values, torch.tensor([[0.0, 0.0]]), torch.tensor([[4.0, 4.0]]))
        >>> particles = torch.tensor([[[2.5, 2.0, 4.0, 4.0], [-8.0, 0.0, 4.0, 4.0]]])  # centres (4.5, 4), (-6, 2)
        >>> move_to_modes(response, particles, torch.tensor([[0.0, 0.0, 4.0, 4.0]]), reach=2.0)
        tensor([[[10.5000,  6.0000,  4.0000,  4.0000],
                 [-8.0000,  0.0000,  4.0000,  4.0000]]])
    """
    values = response.map
    if values.shape[0] != particles.shape[0] or box.shape[0] != particles.shape[0]:
        raise ValueError(f"particles, box: expected one per response map ({values.shape[0]}), got "
                         f"{tuple(particles.shape)} and {tuple(box.shape)}")
    height, width = values.shape[-2:]
    moved = []
    for b in range(values.shape[0]):
        step, origin = response.step[b].to(particles), response.origin[b].to(particles)
        radius = max(1, round(float(reach * box[b, 2:].mean() / step.mean())))
        _, index = F.max_pool2d(values[b : b + 1], 2 * radius + 1, stride=1, padding=radius, return_indices=True)
        centers = particles[b, :, :2] + particles[b, :, 2:] / 2
        cells = ((centers - origin) / step).round().long()
        inside = (cells[:, 0] >= 0) & (cells[:, 0] < width) & (cells[:, 1] >= 0) & (cells[:, 1] < height)
        flat = cells[:, 1].clamp(0, height - 1) * width + cells[:, 0].clamp(0, width - 1)
        mode = index.view(-1)[flat]
        mode_cells = torch.stack([mode % width, mode // width], dim=-1)
        shift = torch.where(inside[:, None], (mode_cells - cells).to(particles) * step, 0.0)
        moved.append(torch.cat([particles[b, :, :2] + shift, particles[b, :, 2:]], dim=-1))
    return torch.stack(moved)


def parabola_vertex(values: torch.Tensor, index: int) -> float:
    """Where between its neighbours the maximum of a sampled curve lies: the vertex of the parabola through
    ``values`` ``(S,)`` at ``index - 1``, ``index`` and ``index + 1`` (equally spaced), in steps from ``index``,
    in [-0.5, 0.5] where ``values[index]`` is the highest of the three; 0 at either end (no neighbour on one
    side) and where the three do not curve down.

    Example:
        >>> xs = torch.arange(5.0) - 2  # the curve -(x - 0.3)^2, sampled at -2 .. 2: highest at x = 0
        >>> round(parabola_vertex(-(xs - 0.3) ** 2, 2), 6)
        0.3
    """
    if index <= 0 or index >= len(values) - 1:
        return 0.0
    before, at, after = (float(v) for v in values[index - 1 : index + 2])
    curvature = before - 2 * at + after
    if not curvature < 0:
        return 0.0
    return 0.5 * (before - after) / curvature


def sparse_rate(rate, frames: int):
    """The weight of one frame's filter standing in for ``frames`` frames of a running mean at ``rate`` (a float
    or a tensor): ``1 - (1 - rate) ** frames``, the weight ``frames`` updates at ``rate`` by that one filter would
    give it together (ECO's sparse update: the model learns every ``frames``-th frame and keeps its memory).

    Example:
        >>> sparse_rate(0.01, 1), round(sparse_rate(0.01, 6), 5)  # 1 is the rate itself, bit for bit
        (0.01, 0.05852)
    """
    if frames < 1:
        raise ValueError(f"frames: expected >= 1, got {frames}")
    return rate if frames == 1 else 1 - (1 - rate) ** frames


def _penalized_peaks(peaks: torch.Tensor, current: torch.Tensor, penalty: float) -> torch.Tensor:
    """SiamFC's scale penalty on the windows' ``peaks`` ``(S,)``: those not ``current`` (``(S,)`` bool) count
    ``penalty`` (in (0, 1]) times theirs, a negative one divided instead, so that the penalty lowers a peak of
    either sign.

    Example:
        >>> _penalized_peaks(torch.tensor([0.5, 0.4, -0.2]), torch.tensor([False, True, False]), 0.5)
        tensor([ 0.2500,  0.4000, -0.4000])
    """
    factor = torch.where(current, 1.0, penalty).to(peaks)
    return torch.where(peaks >= 0, peaks * factor, peaks / factor)


class CorrelationTemplate:
    """One object's correlation filter (the ``template`` section): learnt on its window, updated at ``update``
    from confident estimates, answering where (the response), how sure (LMCF's confidence: :meth:`judge`) and
    how large (a scale search).

    The window is the box grown by ``padding`` times its mean side (Staple), resampled so that its area is
    ``area_side ** 2`` pixels on ``cell``-pixel cells; it keeps the first box's aspect and follows its scale.

    Example:
        >>> frames = torch.rand(1, 3, 120, 160, generator=torch.Generator().manual_seed(1))
        >>> template = CorrelationTemplate()
        >>> template.fit(frames, torch.tensor([60.0, 40.0, 30.0, 30.0]))
        >>> moved = frames.roll((4, 8), dims=(2, 3))  # the scene moved right 8, down 4
        >>> response = template.respond(moved, torch.tensor([60.0, 40.0, 30.0, 30.0]))
        >>> best = torch.tensor([[[x - 15.0, y - 15.0, 30.0, 30.0] for x in range(70, 90) for y in range(50, 60)]])
        >>> best[0, sample_response(response, best).argmax(), :2].tolist()  # centre (83, 59): the box at (68, 44)
        [68.0, 44.0]
    """

    def __init__(self, config=None) -> None:
        self.config = check_section(TemplateConfig() if config is None else config, "template")
        self.numerator: torch.Tensor | None = None
        self.denominator: torch.Tensor | None = None
        self.base_size: torch.Tensor | None = None  # (2,) the first box's (w, h)
        self.base_window: torch.Tensor | None = None  # (2,) its window, pixels
        self.cells: tuple[int, int] | None = None  # (h, w) of the cell grid
        self.window: torch.Tensor | None = None  # (h, w) cosine window
        self.label: torch.Tensor | None = None  # (h, w) label spectrum
        self.filter: torch.Tensor | None = None  # CSR-DCF's per-channel filter (reliability box or map)
        self.channel_weights: torch.Tensor | None = None  # (1, C, 1, 1) its channels' weights
        self.prior: torch.Tensor | None = None  # (h, w) CSR-DCF's location prior on the cell grid
        self.box_mask: torch.Tensor | None = None  # (h, w) the box's cells
        self.history = torch.zeros(3, dtype=torch.float64)  # the judged frames: count, sum of peaks, of APCEs
        # LCT's translation filter (translation_frames: every): (numerator, denominator) learnt on every
        # followed frame, answering for the particle score; the filter above then learns on confident ones
        self.translation: tuple[torch.Tensor, torch.Tensor] | None = None
        self._searched: tuple | None = None  # the last search's frame, the window an update may take, its spectrum
        self.unlearnt = 0  # the frames to learn on since the last update (update_every), blended in at the next
        self._gray: tuple | None = None  # the last frame seen and its grey levels

    @property
    def ready(self) -> bool:
        return self.numerator is not None

    @property
    def constrained(self) -> bool:
        """CSR-DCF's filter (``reliability`` box or map) rather than the joint closed-form one."""
        return self.config.reliability != "none"

    def fit(self, frame: torch.Tensor, box: torch.Tensor, probability: torch.Tensor | None = None) -> None:
        """Learn the filter afresh on ``frame`` ``(1, 3, H, W)`` at ``box`` ``(4,)`` (a new object);
        ``probability`` ``(1, 1, H, W)``: the object's map of the frame, which ``reliability: map`` segments."""
        settings = self.config
        box = box.detach().to(frame.device, frame.dtype).reshape(4)
        size = box[2:].clamp(min=1.0)
        window = size + settings.padding * size.mean()
        normalize = settings.area_side / float(torch.sqrt(window[0] * window[1]))
        side = smooth_size if settings.smooth_grid else round
        columns = max(4, side(float(window[0]) * normalize / settings.cell))
        rows = max(4, side(float(window[1]) * normalize / settings.cell))
        self.base_size, self.base_window, self.cells = size, window, (rows, columns)
        hann = torch.hann_window(rows + 2, periodic=False, device=frame.device, dtype=frame.dtype)[1:-1]
        hann_x = torch.hann_window(columns + 2, periodic=False, device=frame.device, dtype=frame.dtype)[1:-1]
        self.window = hann[:, None] * hann_x[None, :]
        # Staple's sigma: output_sigma_factor times the target's side, on the cell grid
        sigma = float(torch.sqrt(size[0] * size[1])) * normalize * settings.sigma / settings.cell
        self.label = torch.fft.rfft2(gaussian_label((rows, columns), max(sigma, 0.5), frame.device, frame.dtype))
        self.history.zero_()
        self.unlearnt = 0
        if not self.constrained:
            self.numerator, self.denominator = _filter_of_spectrum(self._spectrum(frame, box[None]), self.label)
            self.denominator = self._with_context(frame, box, self.denominator)
            if settings.translation_frames == "every":
                self.translation = (self.numerator, self.denominator)
            return
        # the box keeps the first box's aspect and the window's share of it: its cells are the same every frame
        inner = (float(size[0] / window[0]) * columns, float(size[1] / window[1]) * rows)
        self.prior = location_prior((rows, columns), inner, frame.device, frame.dtype)
        self.box_mask = box_cells((rows, columns), inner, frame.device, frame.dtype)
        spectrum = self._spectrum(frame, box[None])
        self.filter = constrained_filter(spectrum, self.label, self._reliable_cells(frame, box[None], probability),
                                         settings.admm_iterations)
        self.channel_weights = self._weights_of(spectrum, self.filter)
        self._fold_weights()

    def searches_size(self, confident: bool) -> bool:
        """Whether a frame judged ``confident`` (or not) has its size searched: with ``scales > 1``, on the
        confident frames, or on every followed frame with ``scale_frames: every``."""
        return self.config.scales > 1 and (confident or self.config.scale_frames == "every")

    def scale_of(self, box: torch.Tensor) -> torch.Tensor:
        """``(...)`` each box's size relative to the first box (the geometric mean of the two sides' ratios)."""
        ratio = box[..., 2:].to(self.base_size) / self.base_size
        return torch.sqrt(ratio[..., 0] * ratio[..., 1])

    def window_spectrum(self, frame: torch.Tensor, box: torch.Tensor) -> torch.Tensor:
        """The windowed half spectrum ``(1, C, h, w // 2 + 1)`` of the window :meth:`respond` answers on around
        ``box`` ``(4,)``: it reads none of the models, so it can be made while an update of them still runs."""
        return self._spectrum(frame, box.to(frame.device, frame.dtype).reshape(1, 4))

    def respond(self, frame: torch.Tensor, box: torch.Tensor, model: tuple[torch.Tensor, torch.Tensor] | None = None,
                translation: tuple[torch.Tensor, torch.Tensor] | None = None,
                spectrum: torch.Tensor | None = None) -> TemplateResponse:
        """The response around ``box`` ``(4,)`` (the last estimate) on ``frame``, placed in frame pixels;
        ``model`` (and ``translation``): a ``(numerator, denominator)`` to answer with instead of the filter's
        own (and of its translation filter's: the differentiable twin's, carried in its graph); ``spectrum``:
        the window's :meth:`window_spectrum`, where made already."""
        numerator, denominator = (self.numerator, self.denominator) if model is None else model
        translation = self.translation if model is None else translation
        box = box.to(frame.device, frame.dtype).reshape(1, 4)  # a box with grad (the twin's) keeps it
        if spectrum is None:
            spectrum = self._spectrum(frame, box)
        if translation is None:
            return self._placed(self._response(numerator, denominator, spectrum), box)
        # both filters answer on the one window's spectrum: the translation filter for the particle score,
        # the confident frames' filter for LMCF's test
        judged = self._response(numerator, denominator, spectrum)
        return self._placed(self._response(*translation, spectrum), box)._replace(judged=judged)

    def learnt(self, frame: torch.Tensor, box: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """``(numerator, denominator)`` of the filter learnt on ``frame`` at ``box`` ``(4,)`` alone (what
        :meth:`update` blends in; differentiable in the box and the frame)."""
        box = box.to(frame.device, frame.dtype).reshape(1, 4)
        return _filter_of_spectrum(self._spectrum(frame, box), self.label)

    def search_scale(self, frame: torch.Tensor, box: torch.Tensor,
                     model: tuple[torch.Tensor, torch.Tensor] | None = None) -> tuple[float, float]:
        """SAMF's scale step: the filter's peak response at ``box``'s centre over ``scales`` sizes ``scale_step
        ** k`` about it; ``(factor, peak)`` of the best (``(1.0, peak)`` with one scale). With SiamFC's
        ``scale_penalty`` the peaks of the sizes other than the current one count that much less; with
        ``scale_interpolation: parabola`` the factor is ``scale_step ** (k + d)``, ``d`` the
        :func:`parabola_vertex` of the penalised peaks about the best ``k``; and with SiamFC's ``scale_damping``
        it is ``1 + damping (factor - 1)``. The peak is the best window's. The best window's spectrum is kept for
        :meth:`update` (with ``update_window: nearest`` the one nearest a size found between the windows'; with
        ``found`` none then). ``model``: as in :meth:`respond` (then no window is kept)."""
        settings = self.config
        numerator, denominator = (self.numerator, self.denominator) if model is None else model
        count = settings.scales
        exponents = torch.arange(count, device=frame.device, dtype=frame.dtype) - (count - 1) / 2
        factors = settings.scale_step ** exponents
        box = box.detach().to(frame.device, frame.dtype).reshape(1, 4).expand(count, 4)
        spectrum = self._spectra(frame, box, factors)
        response = self._response(numerator, denominator, spectrum)
        peaks = response.flatten(1).max(dim=1).values
        penalized = _penalized_peaks(peaks, exponents == 0, settings.scale_penalty)
        best = int(penalized.argmax())
        factor = float(factors[best])
        if settings.scale_interpolation == "parabola":
            factor *= settings.scale_step ** parabola_vertex(penalized, best)
        if settings.scale_damping < 1.0:
            factor = 1.0 + settings.scale_damping * (factor - 1.0)
        between = settings.scale_damping < 1.0 or factor != float(factors[best])
        if model is not None or (between and settings.update_window == "found"):
            self._searched = None  # the window learnt from is the size found's, not a searched one
            return factor, float(peaks[best])
        # the window where a confident frame's update learns (the best one, or the one nearest a size found
        # between them): its spectrum is kept so that the window is not cropped, described and transformed twice
        nearest = int((torch.log(factors) - math.log(factor)).abs().argmin()) if between else best
        centers, sizes = self._windows(box[nearest : nearest + 1], factors[nearest])
        self._searched = (frame, centers, sizes * (factor / float(factors[nearest])), spectrum[nearest : nearest + 1])
        return factor, float(peaks[best])

    def locate(self, frame: torch.Tensor, boxes: torch.Tensor) -> tuple[torch.Tensor, TemplateResponse]:
        """Where the object is, searched in the windows of ``boxes`` ``(M, 4)`` at once: the box ``(4,)`` (the
        size of the first of ``boxes``) at the highest peak, and that window's response."""
        boxes = boxes.detach().to(frame.device, frame.dtype).reshape(-1, 4)
        response = self._response(self.numerator, self.denominator, self._spectrum(frame, boxes))
        placed = self._placed(response, boxes)
        peaks, cells = response.flatten(1).max(dim=1)
        best = int(peaks.argmax())
        columns = response.shape[-1]
        peak = int(cells[best])
        center = placed.origin[best] + torch.tensor([peak % columns, peak // columns], device=frame.device,
                                                    dtype=frame.dtype) * placed.step[best]
        size = boxes[best, 2:]
        chosen = TemplateResponse(response[best : best + 1], placed.origin[best : best + 1], placed.step[best : best + 1])
        return torch.cat([center - size / 2, size]), chosen

    def judge(self, response: TemplateResponse, remember: bool = True) -> bool:
        """LMCF's test of a frame's response ``(1, 1, h, w)``: confident when its peak and its APCE are at
        least ``peak_ratio`` and ``apce_ratio`` of their means over the frames so far (the first frame, with no
        history, is). With ``remember`` the frame joins the means: a confident one always, any with
        ``history: every``; a candidate window tested while searching passes ``remember=False``. With
        ``history_span: model`` the means are running ones at the filter's rate ``update`` once the frames
        judged outnumber its memory (``1 / update``)."""
        values = response.map if response.judged is None else response.judged
        peak = float(values.flatten().max())
        apce = float(average_peak_correlation_energy(values)[0])
        count, peaks, apces = self.history.tolist()
        settings = self.config
        confident = count == 0 or (peak >= settings.peak_ratio * peaks / count
                                   and apce >= settings.apce_ratio * apces / count)
        if remember and (confident or settings.history == "every"):
            judged = torch.tensor([1.0, peak, apce], dtype=torch.float64)
            if settings.history_span == "model":
                # the mean of the frames so far until they are as many as the filter remembers, then a running
                # mean at its rate (kept as a sum, count times the mean, as the clip's)
                rate = max(settings.update, 1 / (count + 1))
                means = (1 - rate) * self.history[1:] / max(count, 1) + rate * judged[1:]
                self.history = torch.cat([self.history[:1] + 1, means * (count + 1)])
            else:
                self.history += judged
        return confident

    def update(self, frame: torch.Tensor, box: torch.Tensor, probability: torch.Tensor | None = None,
               confident: bool = True) -> None:
        """Blend in the filter learnt at a confident estimate ``box`` at ``update`` (Staple's running mean of the
        numerator and the denominator; CSR-DCF's of the filter and its channel weights); ``probability``: as
        in :meth:`fit`. ``confident=False``: a followed frame the filter doubts, which only the translation
        filter (``translation_frames: every``) learns from; without one, nothing changes. With ``update_every``
        k > 1 only every k-th such call learns, at :func:`sparse_rate` of k frames (ECO's sparse update)."""
        if not confident and self.translation is None:
            return
        self.unlearnt += 1
        if self.unlearnt < self.config.update_every:  # ECO's sparse update: this frame waits for the next due one
            self._searched = None
            return
        rate = sparse_rate(self.config.update, self.unlearnt)
        self.unlearnt = 0
        box = box.detach().to(frame.device, frame.dtype).reshape(1, 4)
        spectrum = None
        if self._searched is not None and self._searched[0] is frame:
            _, centers, sizes, searched = self._searched
            wanted_centers, wanted_sizes = self._windows(box, 1.0)
            if torch.allclose(centers, wanted_centers, atol=1e-3) and torch.allclose(sizes, wanted_sizes, atol=1e-3):
                spectrum = searched
        self._searched = None
        if self.constrained:
            if spectrum is None:
                spectrum = self._spectrum(frame, box)
            learnt = constrained_filter(spectrum, self.label, self._reliable_cells(frame, box, probability),
                                        self.config.admm_iterations)
            self.filter = (1 - rate) * self.filter + rate * learnt
            weights = (1 - rate) * self.channel_weights + rate * self._weights_of(spectrum, learnt)
            self.channel_weights = weights / weights.sum(dim=1, keepdim=True)
            self._fold_weights()
            return
        if spectrum is None:
            numerator, denominator = self.learnt(frame, box.detach())
        else:
            numerator, denominator = _filter_of_spectrum(spectrum, self.label)
        denominator = self._with_context(frame, box[0], denominator)
        if self.translation is not None:
            translation_numerator, translation_denominator = self.translation
            self.translation = ((1 - rate) * translation_numerator + rate * numerator,
                                (1 - rate) * translation_denominator + rate * denominator)
        if confident:
            self.numerator = (1 - rate) * self.numerator + rate * numerator
            self.denominator = (1 - rate) * self.denominator + rate * denominator

    def _with_context(self, frame: torch.Tensor, box: torch.Tensor, denominator: torch.Tensor) -> torch.Tensor:
        """``denominator`` ``(1, 1, h, w // 2 + 1)`` of a filter learnt at ``box`` ``(4,)``, with CACF's context
        term where ``context_weight`` is set: the weight times the summed energy ``sum_j sum_c |X_j,c|^2`` of
        the four windows one box height above and below and one box width left and right of it (Mueller et al.
        2017: the filter's ridge regression asked to answer 0 on them, whose closed form adds their energy to
        the denominator)."""
        weight = self.config.context_weight
        if weight == 0:
            return denominator
        width, height = box[2], box[3]
        zero = torch.zeros_like(width)
        moves = torch.stack([torch.stack([zero, -height]), torch.stack([-width, zero]),
                             torch.stack([zero, height]), torch.stack([width, zero])])
        beside = torch.cat([box[:2] + moves, box[2:].expand(4, 2)], dim=1)
        spectra = self._spectra(frame, beside, torch.ones(4, device=frame.device, dtype=frame.dtype))
        energy = (spectra.real ** 2 + spectra.imag ** 2).sum(dim=(0, 1), keepdim=True)
        return denominator + weight * energy

    # -- CSR-DCF's filter ----------------------------------------------------------------------------------
    def _reliable_cells(self, frame: torch.Tensor, boxes: torch.Tensor, probability: torch.Tensor | None) -> torch.Tensor:
        """``(1, 1, h, w)`` the cells the filter may use: the box's, or (``reliability: map``, with a map) the
        :func:`reliability_mask` of the window's map and colours."""
        if self.config.reliability == "box" or probability is None:
            return self.box_mask[None, None]
        centers, sizes = self._windows(boxes, 1.0)
        rows, columns = self.cells
        cell = self.config.cell
        source = torch.cat([frame, probability.to(frame)], dim=1)
        window = F.avg_pool2d(crop_windows(source, centers, sizes, (rows * cell, columns * cell)), cell)
        # the CRF's energy on the window's pixels summed over each cell: a cell's unary is cell^2 pixels', a
        # boundary between two cells cell pixels' pairwise terms, so on cells the pairwise weight is gamma / cell
        return reliability_mask(window[:, 3:], window[:, :3], self.prior, self.box_mask,
                                self.config.reliability_smoothing / cell)

    def _weights_of(self, spectrum: torch.Tensor, conj_filter: torch.Tensor) -> torch.Tensor:
        channels = spectrum.shape[1]
        if not self.config.channel_weights:
            return spectrum.real.new_full((1, channels, 1, 1), 1.0 / channels)
        return channel_reliability(spectrum, conj_filter, self.cells)[..., None, None]

    def _fold_weights(self) -> None:
        """The response's model: the weighted per-channel filters, with no denominator."""
        self.numerator, self.denominator = self.filter * self.channel_weights, None

    # -- geometry ------------------------------------------------------------------------------------------
    def _windows(self, boxes: torch.Tensor, factors) -> tuple[torch.Tensor, torch.Tensor]:
        centers = boxes[:, :2] + boxes[:, 2:] / 2
        scale = self.scale_of(boxes) * torch.as_tensor(factors, device=boxes.device, dtype=boxes.dtype)
        return centers, self.base_window.to(boxes)[None] * scale.reshape(-1, 1)

    def _features(self, frame: torch.Tensor, boxes: torch.Tensor, factors) -> torch.Tensor:
        centers, sizes = self._windows(boxes, factors)
        rows, columns = self.cells
        cell = self.config.cell
        features = CELL_FEATURES[self.config.features]
        patches = crop_windows(self._source(frame).expand(len(boxes), -1, -1, -1), centers, sizes,
                               (rows * cell, columns * cell))
        return features(patches, cell)

    def _spectra(self, frame: torch.Tensor, boxes: torch.Tensor, factors: torch.Tensor) -> torch.Tensor:
        """The windowed spectra ``(M, C, h, w // 2 + 1)`` of the windows of ``boxes`` ``(M, 4)`` times
        ``factors`` ``(M,)``: each window's its own crop's, so on a spare core half of them are made there (the
        grey levels, where the features read them, made first, once)."""
        self._source(frame)
        return in_parts(lambda part: self._spectrum(frame, boxes[part], factors[part]), len(boxes))

    def _spectrum(self, frame: torch.Tensor, boxes: torch.Tensor, factors=1.0) -> torch.Tensor:
        """The windowed half spectra ``(M, C, h, w // 2 + 1)`` of the windows of ``boxes`` ``(M, 4)`` times
        ``factors`` (``template.transform``'s)."""
        return _windowed_spectrum(self._features(frame, boxes, factors), self.window,
                                  TRANSFORMS[self.config.transform].forward)

    def _response(self, numerator: torch.Tensor, denominator: torch.Tensor | None,
                  spectrum: torch.Tensor) -> torch.Tensor:
        """The response ``(M, 1, h, w)`` of the filter ``(numerator, denominator)`` on the windows' ``spectrum``
        (:func:`filter_response`'s, by ``template.transform``'s inverse)."""
        return _response_of_spectrum(numerator, denominator, spectrum, self.cells, self.config.regularization,
                                     TRANSFORMS[self.config.transform].inverse_shifted)

    def _source(self, frame: torch.Tensor) -> torch.Tensor:
        """What the cells' features read: ``frame``, or for features of grey levels alone its grey levels (made
        once a frame, and the windows cropped from that)."""
        if getattr(CELL_FEATURES[self.config.features], "reads_color", False):
            return frame
        gray = self._gray  # read once: an update on the spare core may set it for another frame meanwhile
        if gray is None or gray[0] is not frame:
            gray = self._gray = (frame, rgb_to_grayscale(frame))
        return gray[1]

    def _placed(self, response: torch.Tensor, boxes: torch.Tensor) -> TemplateResponse:
        centers, sizes = self._windows(boxes, 1.0)
        rows, columns = self.cells
        step = sizes / torch.tensor([columns, rows], device=sizes.device, dtype=sizes.dtype)
        origin = centers - torch.tensor([columns // 2, rows // 2], device=sizes.device, dtype=sizes.dtype) * step
        return TemplateResponse(response, origin, step)
