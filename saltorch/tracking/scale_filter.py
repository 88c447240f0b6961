"""DSST's scale filter (Danelljan et al. 2014, "Accurate scale estimation for robust visual tracking"; CSRT
estimates the size with it), beyond the paper: a 1-D correlation filter over ``S`` sizes of the target.

The translation filter of :mod:`~saltorch.tracking.template` can search the size itself (``template.
scale_search: windows``, SAMF's pool: ``scales`` windows each described and transformed whole). DSST's filter
(``scale_search: dsst``) answers the same question on far less: each of ``S`` sizes of the target alone (no
padding) is resampled to about ``scale_model_area`` pixels and described by fHOG, the ``S`` descriptions are
weighted by a Hann window over the sizes, and a filter along the size axis (one 1-D FFT per feature) is learnt
to answer with a Gaussian peaked at the current size:

* :func:`scale_factors`, :func:`scale_label`, :func:`scale_window`: DSST's ``S`` factors ``step ** (ceil(S / 2)
  - 1 - k)`` (the largest first, 1 at index ``ceil(S / 2) - 1``), its label, of sigma ``scale_sigma x sqrt(S)``
  peaked there, and its Hann window over the sizes;
* :func:`scale_samples`: the sizes' fHOG cells, flattened;
* :func:`learn_scale_filter` / :func:`scale_response`: ``Y conj(X_d)`` and ``sum_d |X_d|^2``, and the response
  ``sum_d conj(H_d) Z_d / (sum_d |X_d|^2 + lambda)`` along the sizes;
* :class:`ScaleFilter`: one object's (the ``template`` section's ``scale_*`` keys), fit, searched and updated
  where the translation filter is (its first box, then its confident estimates).

Shapes: a frame ``(1, 3, H, W)`` RGB in [0, 1]; a box ``(4,)`` ``(x, y, w, h)`` pixels; samples ``(S, D)``;
spectra along the sizes are half spectra (``rfft``: the samples are real) ``(S // 2 + 1, D)`` complex and
``(S // 2 + 1,)`` real. Everything is differentiable in the samples.
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F
from kornia.color import rgb_to_grayscale

from saltorch.config import TemplateConfig, check_section
from saltorch.tracking.template import crop_windows, felzenszwalb_features

__all__ = [
    "ScaleFilter",
    "learn_scale_filter",
    "scale_factors",
    "scale_label",
    "scale_response",
    "scale_samples",
    "scale_window",
]


def scale_factors(count: int, step: float, device=None, dtype=torch.float32) -> torch.Tensor:
    """DSST's ``count`` size factors ``step ** (ceil(count / 2) - 1 - k)``, ``k = 0 .. count - 1``: ``(count,)``,
    the largest first, 1 at index ``ceil(count / 2) - 1``.

    Example:
        >>> scale_factors(5, 2.0).tolist()
        [4.0, 2.0, 1.0, 0.5, 0.25]
    """
    exponents = math.ceil(count / 2) - 1 - torch.arange(count, device=device, dtype=dtype)
    return step ** exponents


def scale_label(count: int, sigma_factor: float, device=None, dtype=torch.float32) -> torch.Tensor:
    """DSST's desired response over the sizes, ``(count,)``: a Gaussian of sigma ``sigma_factor * sqrt(count)``
    sizes peaked at the current size (index ``ceil(count / 2) - 1``, where :func:`scale_factors` is 1)."""
    offsets = torch.arange(count, device=device, dtype=dtype) - (math.ceil(count / 2) - 1)
    sigma = sigma_factor * math.sqrt(count)
    return torch.exp(-0.5 * offsets ** 2 / sigma ** 2)


def scale_window(count: int, device=None, dtype=torch.float32) -> torch.Tensor:
    """DSST's Hann window over the sizes, ``(count,)``: MATLAB's ``hann(count)`` (no zero at either end), and for
    an even count ``hann(count + 1)`` without its first value."""
    if count % 2:
        return torch.hann_window(count + 2, periodic=False, device=device, dtype=dtype)[1:-1]
    return torch.hann_window(count + 3, periodic=False, device=device, dtype=dtype)[2:-1]


def scale_samples(frame: torch.Tensor, center: torch.Tensor, sizes: torch.Tensor, cells: tuple[int, int],
                  cell: int = 4) -> torch.Tensor:
    """The fHOG cells of each size of the target: ``frame`` ``(1, C, H, W)`` (RGB or grey, [0, 1]), ``center``
    ``(2,)`` ``(x, y)`` and ``sizes`` ``(S, 2)`` ``(w, h)`` pixels -> ``(S, 28 * rows * columns)`` for ``cells``
    ``(rows, columns)``.

    Each size is resampled to ``rows * cell`` by ``columns * cell`` pixels. Where that shrinks it by ``k >= 2``
    times (at most 4) it is first sampled ``k`` times finer and averaged over ``k x k`` pixels, as the area
    resampling DSST shrinks with: bilinear sampling alone would alias the gradients fHOG reads.
    """
    rows, columns = cells
    height, width = rows * cell, columns * cell
    count = sizes.shape[0]
    shrink = float((sizes[:, 0] / width).max().clamp(min=(sizes[:, 1] / height).max()))
    fine = max(1, min(4, int(shrink)))
    gray = rgb_to_grayscale(frame) if frame.shape[1] == 3 else frame
    centers = center.to(frame).reshape(1, 2).expand(count, 2)
    patches = crop_windows(gray.expand(count, -1, -1, -1), centers, sizes.to(frame), (height * fine, width * fine))
    if fine > 1:
        patches = F.avg_pool2d(patches, fine)
    return felzenszwalb_features(patches, cell).flatten(1)


def learn_scale_filter(samples: torch.Tensor, label_spectrum: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """The numerator ``Y conj(X_d)`` ``(S // 2 + 1, D)`` and denominator ``sum_d |X_d|^2`` ``(S // 2 + 1,)`` of
    the scale filter learnt on ``samples`` ``(S, D)`` (already windowed), for the label's half spectrum ``(S //
    2 + 1,)``: every feature ``d`` has its own 1-D filter along the sizes."""
    spectrum = torch.fft.rfft(samples, dim=0)
    numerator = label_spectrum[:, None] * spectrum.conj()
    denominator = (spectrum.real ** 2 + spectrum.imag ** 2).sum(dim=1)
    return numerator, denominator


def scale_response(numerator: torch.Tensor, denominator: torch.Tensor, samples: torch.Tensor,
                   regularization: float) -> torch.Tensor:
    """The scale filter's response on ``samples`` ``(S, D)`` (windowed): ``(S,)`` real, the size at index ``k``
    answering at ``k`` (the label's peak stays where the current size is).

    Example:
        >>> samples = torch.randn(9, 40)
        >>> label = torch.fft.rfft(scale_label(9, 0.25))
        >>> numerator, denominator = learn_scale_filter(samples, label)
        >>> int(scale_response(numerator, denominator, samples.roll(2, dims=0), 1e-2).argmax())  # 2 sizes on: 4 + 2
        6
    """
    spectrum = torch.fft.rfft(samples, dim=0)
    answer = (numerator * spectrum).sum(dim=1) / (denominator + regularization)
    return torch.fft.irfft(answer, n=samples.shape[0], dim=0)


class ScaleFilter:
    """One object's DSST scale filter (the ``template`` section: ``scales`` sizes ``scale_step`` apart, samples of
    ``scale_model_area`` pixels on ``cell``-pixel cells, label sigma ``scale_sigma``, learning rate
    ``scale_rate``, lambda ``scale_regularization``).

    Example:
        >>> frame = torch.rand(1, 3, 120, 160, generator=torch.Generator().manual_seed(0))
        >>> scale = ScaleFilter()
        >>> scale.fit(frame, torch.tensor([50.0, 30.0, 60.0, 60.0]))
        >>> scale.search(frame, torch.tensor([50.0, 30.0, 60.0, 60.0]))[0]  # the same frame: the same size
        1.0
    """

    def __init__(self, config: TemplateConfig | None = None) -> None:
        if config is None:
            config = TemplateConfig(scale_search="dsst", scales=33)
        self.config = check_section(config, "template")
        self.cells: tuple[int, int] | None = None  # (rows, columns) of each sample's cells
        self.numerator: torch.Tensor | None = None
        self.denominator: torch.Tensor | None = None
        self._factors = self._window = self._label = None
        self._gray: tuple | None = None  # the last frame seen and its grey levels (searched, then updated on)

    def fit(self, frame: torch.Tensor, box: torch.Tensor) -> None:
        """Learn afresh on ``frame`` ``(1, 3, H, W)`` at ``box`` ``(4,)`` (a new object): the samples' cell grid
        keeps this box's aspect at ``scale_model_area`` pixels (DSST: the box's own size where it is smaller)."""
        settings = self.config
        box = box.detach().to(frame.device, frame.dtype).reshape(4)
        size = box[2:].clamp(min=1.0)
        shrink = min(1.0, math.sqrt(settings.scale_model_area / float(size[0] * size[1])))
        self.cells = (max(2, math.floor(float(size[1]) * shrink / settings.cell)),
                      max(2, math.floor(float(size[0]) * shrink / settings.cell)))
        count = settings.scales
        self._factors = scale_factors(count, settings.scale_step, frame.device, frame.dtype)
        self._window = scale_window(count, frame.device, frame.dtype)
        self._label = torch.fft.rfft(scale_label(count, settings.scale_sigma, frame.device, frame.dtype))
        self.numerator, self.denominator = learn_scale_filter(self._samples(frame, box), self._label)

    def search(self, frame: torch.Tensor, box: torch.Tensor) -> tuple[float, float]:
        """The size factor of ``box`` ``(4,)`` on ``frame`` whose sample the filter answers most strongly, and
        that answer: ``(factor, peak)``."""
        box = box.detach().to(frame.device, frame.dtype).reshape(4)
        response = scale_response(self.numerator, self.denominator, self._samples(frame, box),
                                  self.config.scale_regularization)
        best = int(response.argmax())
        return float(self._factors[best]), float(response[best])

    def update(self, frame: torch.Tensor, box: torch.Tensor) -> None:
        """Blend in the filter learnt at a confident estimate ``box`` at ``scale_rate`` (DSST's running mean of
        the numerator and the denominator)."""
        box = box.detach().to(frame.device, frame.dtype).reshape(4)
        numerator, denominator = learn_scale_filter(self._samples(frame, box), self._label)
        rate = self.config.scale_rate
        self.numerator = (1 - rate) * self.numerator + rate * numerator
        self.denominator = (1 - rate) * self.denominator + rate * denominator

    def _samples(self, frame: torch.Tensor, box: torch.Tensor) -> torch.Tensor:
        if self._gray is None or self._gray[0] is not frame:
            self._gray = (frame, rgb_to_grayscale(frame) if frame.shape[1] == 3 else frame)
        center = box[:2] + box[2:] / 2
        sizes = box[2:].clamp(min=1.0)[None] * self._factors[:, None]
        return scale_samples(self._gray[1], center, sizes, self.cells, self.config.cell) * self._window[:, None]
