"""DSST's scale filter: its factors, label and window against DSST's MATLAB formulas, the filter against the
1-D DFT written out in numpy, gradcheck, and the size of a zoomed scene found."""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest
import torch
from helpers import zoomed

from saltorch.config import ConfigError, TemplateConfig, load_config
from saltorch.tracking.learning import LearnableTracker
from saltorch.tracking.scale_filter import (
    ScaleFilter,
    learn_scale_filter,
    scale_factors,
    scale_label,
    scale_response,
    scale_samples,
    scale_window,
)
from saltorch.tracking.template import crop_windows, felzenszwalb_features
from saltorch.tracking.tracker import SalientTracker


def test_factors_label_and_window_are_dsst_matlab_formulas():
    # dsst.m: ss = (1:n) - ceil(n/2); ys = exp(-0.5 * ss.^2 / scale_sigma^2) with scale_sigma = n / sqrt(n) * 1/4;
    # scaleFactors = scale_step .^ (ceil(n/2) - (1:n)); scale_window = hann(n) (hann(n+1)(2:end) for even n)
    for n in (33, 17, 8):
        k = np.arange(1, n + 1)
        sigma = n / math.sqrt(n) * 0.25
        assert np.allclose(scale_label(n, 0.25, dtype=torch.float64).numpy(),
                           np.exp(-0.5 * (k - math.ceil(n / 2)) ** 2 / sigma ** 2))
        assert np.allclose(scale_factors(n, 1.02, dtype=torch.float64).numpy(), 1.02 ** (math.ceil(n / 2) - k))
        # MATLAB's hann(N): 0.5 * (1 - cos(2 pi j / (N + 1))), j = 1..N
        def hann(length):
            return 0.5 * (1 - np.cos(2 * np.pi * np.arange(1, length + 1) / (length + 1)))
        expected = hann(n) if n % 2 else hann(n + 1)[1:]
        assert np.allclose(scale_window(n, dtype=torch.float64).numpy(), expected)
    assert float(scale_factors(33, 1.02)[16]) == 1.0 and int(scale_label(33, 0.25).argmax()) == 16


def test_filter_and_response_against_the_dft_written_out():
    generator = torch.Generator().manual_seed(3)
    trained = torch.randn(9, 12, generator=generator, dtype=torch.float64)
    tested = torch.randn(9, 12, generator=generator, dtype=torch.float64)
    label = scale_label(9, 0.25, dtype=torch.float64)
    numerator, denominator = learn_scale_filter(trained, torch.fft.rfft(label))
    response = scale_response(numerator, denominator, tested, 0.01)

    # DSST's formula on the full spectra, the DFT as a matrix: real(ifft(sum_d Y conj(X_d) Z_d / (sum_d |X_d|^2
    # + lambda)))
    count = 9
    dft = np.exp(-2j * np.pi * np.outer(np.arange(count), np.arange(count)) / count)
    x, z, y = dft @ trained.numpy(), dft @ tested.numpy(), dft @ label.numpy()
    answer = (y[:, None] * np.conj(x) * z).sum(axis=1) / ((np.abs(x) ** 2).sum(axis=1) + 0.01)
    expected = np.real(np.conj(dft) @ answer / count)
    assert np.allclose(response.numpy(), expected, atol=1e-12)
    # the samples it learnt on answer with the label itself, up to lambda's shrinkage
    itself = scale_response(numerator, denominator, trained, 0.0)
    assert torch.allclose(itself, label, atol=1e-9)


def test_gradcheck_of_the_filter_and_its_response():
    generator = torch.Generator().manual_seed(4)
    trained = torch.randn(7, 5, generator=generator, dtype=torch.float64, requires_grad=True)
    tested = torch.randn(7, 5, generator=generator, dtype=torch.float64, requires_grad=True)
    label = torch.fft.rfft(scale_label(7, 0.25, dtype=torch.float64))

    def answer(a, b):
        numerator, denominator = learn_scale_filter(a, label)
        return scale_response(numerator, denominator, b, 0.01)

    assert torch.autograd.gradcheck(answer, (trained, tested))


def _textured(height: int, width: int, seed: int) -> torch.Tensor:
    rng = np.random.default_rng(seed)
    coarse = rng.random((3, height // 4 + 1, width // 4 + 1)).astype(np.float32)
    image = cv2.resize(coarse.transpose(1, 2, 0), (width, height), interpolation=cv2.INTER_CUBIC)
    return torch.from_numpy(np.clip(image, 0, 1)).permute(2, 0, 1)[None].contiguous()


@pytest.mark.parametrize("side", [40.0, 90.0])  # a box under the model's 512 px, and one shrunk to it
def test_scale_filter_finds_the_zoom_of_the_scene(side):
    frame = _textured(200, 240, seed=5) * 0.5
    frame[..., 100 - int(side) // 2:100 + int(side) // 2, 120 - int(side) // 2:120 + int(side) // 2] = \
        _textured(int(side), int(side), seed=6)
    box = torch.tensor([120 - side / 2, 100 - side / 2, side, side])
    scale = ScaleFilter(TemplateConfig(scale_search="dsst", scales=33))
    scale.fit(frame, box)
    assert scale.search(frame, box)[0] == 1.0
    for steps in (-4, -2, 3, 6):
        zoom = 1.02 ** steps
        factor, _ = scale.search(zoomed(frame, (120.0, 100.0), zoom), box)
        assert abs(math.log(factor / zoom)) <= math.log(1.02) + 1e-6, (steps, factor)


def test_update_is_a_running_mean_at_the_scale_rate():
    frame = _textured(120, 160, seed=1)
    box = torch.tensor([50.0, 30.0, 60.0, 40.0])
    scale = ScaleFilter(TemplateConfig(scale_search="dsst", scales=9, scale_rate=0.25))
    scale.fit(frame, box)
    numerator, denominator = scale.numerator.clone(), scale.denominator.clone()
    other = _textured(120, 160, seed=2)
    scale.update(other, box)
    new_numerator, new_denominator = learn_scale_filter(scale._samples(other, box), scale._label)
    assert torch.allclose(scale.numerator, 0.75 * numerator + 0.25 * new_numerator)
    assert torch.allclose(scale.denominator, 0.75 * denominator + 0.25 * new_denominator)
    # the samples' grid keeps the box's aspect at about scale_model_area px: 60 x 40 -> 27.7 x 18.5 -> 6 x 4 cells
    assert scale.cells == (4, 6)


def test_samples_shrunk_a_lot_are_averaged_first():
    # stripes of period 2 px shrunk 4x, the window 0.3 px off the pixel grid: averaged over the pixels first
    # they are a flat grey of 0.5, where bilinear sampling alone reads 0.3 px from one stripe (0.2 every sample)
    stripes = torch.zeros(1, 1, 160, 160)
    stripes[..., 1::2] = 1.0
    center, size = torch.tensor([80.3, 80.0]), torch.tensor([[128.0, 128.0]])
    samples = scale_samples(stripes, center, size, (8, 8), 4)
    flat = felzenszwalb_features(torch.full((1, 1, 32, 32), 0.5), 4).flatten(1)
    assert (samples - flat).abs().max() < 0.01
    sampled = crop_windows(stripes, center[None], size, (32, 32))
    assert torch.allclose(sampled, torch.full_like(sampled, 0.2), atol=1e-5)


def test_scale_search_is_one_config_error_and_refused_by_the_twin():
    with pytest.raises(ConfigError, match="template.scale_search"):
        load_config(None, ["template.scale_search=pyramid"])
    config = load_config(None, ["template.scale_search=dsst", "template.scales=33"])
    with pytest.raises(ValueError, match="template.scale_search"):
        LearnableTracker(config)


def test_the_tracker_follows_a_zoom_with_the_scale_filter():
    # a camera zooming in 1 % a frame about the target: with template.scale_search: dsst the object's scale
    # filter (not the template's windows) sizes the box, which follows the zoom
    frame = _textured(200, 240, seed=5) * 0.5
    frame[..., 80:120, 100:140] = _textured(40, 40, seed=6)
    box = torch.tensor([100.0, 80.0, 40.0, 40.0])
    config = load_config("configs/target_aware.yaml", ["template.scale_search=dsst", "template.scales=33",
                                                        "tracker.init=groundtruth"])
    tracker = SalientTracker(config)
    tracker.init(frame, box)
    assert isinstance(tracker.objects[0].scale_filter, ScaleFilter)
    for index in range(1, 31):
        step = tracker.step(zoomed(frame, (120.0, 100.0), 1.01 ** index))
    assert step.box[2:].tolist() == pytest.approx([40 * 1.01 ** 30] * 2, rel=0.06)
    assert step.box[:2].add(step.box[2:] / 2).tolist() == pytest.approx([120.0, 100.0], abs=2.0)


def test_the_scale_filter_does_not_drift_on_a_still_noisy_scene():
    # a tall thin target (21 x 95 px: its samples 2 cells wide, as Woman's), 40 frames of fresh noise, each
    # searched, resized and learnt from: the size found stays the first
    frame = _textured(240, 320, seed=5) * 0.5
    frame[..., 70:165, 150:171] = _textured(95, 21, seed=6)
    box = torch.tensor([150.0, 70.0, 21.0, 95.0])
    scale = ScaleFilter(TemplateConfig(scale_search="dsst", scales=33))
    scale.fit(frame, box)
    assert scale.cells == (12, 2)
    generator = torch.Generator().manual_seed(0)
    for _ in range(40):
        noisy = (frame + 0.03 * torch.randn(frame.shape, generator=generator)).clamp(0, 1)
        factor, _ = scale.search(noisy, box)
        box = torch.cat([box[:2] + box[2:] * (1 - factor) / 2, box[2:] * factor])
        scale.update(noisy, box)
    assert box.tolist() == pytest.approx([150.0, 70.0, 21.0, 95.0], abs=1e-4)
