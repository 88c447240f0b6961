"""saltorch.tracking.template: the correlation filter's features, crops, learning, response, APCE and placement, each
against a plain reference (a loop, OpenCV, a case worked by hand), and the filter's gradients in float64."""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest
import torch
from helpers import zoomed

from saltorch.config import TemplateConfig
from saltorch.tracking.filter import resize_boxes
from saltorch.tracking.template import (
    _penalized_peaks,
    CorrelationTemplate,
    TemplateResponse,
    crop_windows,
    filter_response,
    gaussian_label,
    average_peak_correlation_energy,
    box_cells,
    channel_reliability,
    constrained_filter,
    felzenszwalb_features,
    gradient_histogram_features,
    learn_filter,
    location_prior,
    parabola_vertex,
    reliability_mask,
    sample_response,
    smooth_size,
    sparse_rate,
)


def _textured(height: int, width: int, seed: int = 0) -> torch.Tensor:
    """A smooth random texture (a frame with structure at several scales), ``(1, 3, H, W)`` in [0, 1]."""
    rng = np.random.default_rng(seed)
    image = np.zeros((height, width, 3), np.float32)
    for cell in (4, 9, 23):
        coarse = rng.random((height // cell + 2, width // cell + 2, 3)).astype(np.float32)
        image += cv2.resize(coarse, (width, height), interpolation=cv2.INTER_CUBIC)
    image = (image - image.min()) / (image.max() - image.min())
    return torch.from_numpy(image).permute(2, 0, 1)[None].contiguous()


def _reference_histograms(patch: np.ndarray, cell: int, bins: int, period: float) -> tuple[np.ndarray, np.ndarray]:
    """The grey levels and each cell's orientation histogram, ``bins`` over ``period``, by loops over pixels."""
    gray = 0.299 * patch[0] + 0.587 * patch[1] + 0.114 * patch[2]
    height, width = gray.shape
    padded = np.pad(gray, 1, mode="edge")
    histogram = np.zeros((bins, height, width))
    for y in range(height):
        for x in range(width):
            gx = (padded[y + 1, x + 2] - padded[y + 1, x]) / 2
            gy = (padded[y + 2, x + 1] - padded[y, x + 1]) / 2
            magnitude = math.sqrt(gx * gx + gy * gy + 1e-12)
            position = (math.atan2(gy, gx) % period) / period * bins - 0.5
            lower = math.floor(position)
            share = position - lower
            histogram[lower % bins, y, x] += magnitude * (1 - share)
            histogram[(lower + 1) % bins, y, x] += magnitude * share
    rows, columns = height // cell, width // cell
    return gray, histogram.reshape(bins, rows, cell, columns, cell).sum(axis=(2, 4))


def _reference_features(patch: np.ndarray, cell: int, orientations: int) -> np.ndarray:
    """The HOG-like features by loops over pixels and cells (the definition, written plainly)."""
    gray, cells = _reference_histograms(patch, cell, orientations, math.pi)
    rows, columns = cells.shape[1:]
    energy = (cells ** 2).sum(axis=0)
    out = np.zeros((orientations + 1, rows, columns))
    for i in range(rows):
        for j in range(columns):
            block = sum(energy[min(max(i + di, 0), rows - 1), min(max(j + dj, 0), columns - 1)]
                        for di in (-1, 0, 1) for dj in (-1, 0, 1))
            out[:orientations, i, j] = np.minimum(cells[:, i, j] / math.sqrt(block + 1e-6), 0.2)
            out[orientations, i, j] = gray[i * cell:(i + 1) * cell, j * cell:(j + 1) * cell].mean() - 0.5
    return out


def _reference_felzenszwalb(patch: np.ndarray, cell: int, orientations: int) -> np.ndarray:
    """fHOG by loops over pixels and cells, as Felzenszwalb et al. define it: signed histograms over the circle,
    their unsigned fold, each normalised by the four 2x2 blocks around the cell, truncated, summed x 0.5."""
    directions = 2 * orientations
    gray, signed = _reference_histograms(patch, cell, directions, 2 * math.pi)
    rows, columns = signed.shape[1:]
    unsigned = signed[:orientations] + signed[orientations:]
    energy = (unsigned ** 2).sum(axis=0)

    def at(i, j):  # the grid's border replicated
        return energy[min(max(i, 0), rows - 1), min(max(j, 0), columns - 1)]

    out = np.zeros((3 * orientations + 1, rows, columns))
    for i in range(rows):
        for j in range(columns):
            for di in (-1, 0):
                for dj in (-1, 0):
                    norm = math.sqrt(sum(at(i + di + a, j + dj + b) for a in (0, 1) for b in (0, 1)) + 1e-6)
                    out[:directions, i, j] += 0.5 * np.minimum(signed[:, i, j] / norm, 0.2)
                    out[directions:3 * orientations, i, j] += 0.5 * np.minimum(unsigned[:, i, j] / norm, 0.2)
            out[-1, i, j] = gray[i * cell:(i + 1) * cell, j * cell:(j + 1) * cell].mean() - 0.5
    return out


@pytest.mark.parametrize("features, reference, channels", [
    (gradient_histogram_features, _reference_features, 10),
    (felzenszwalb_features, _reference_felzenszwalb, 28),
])
def test_cell_features_match_their_definition_written_as_loops(features, reference, channels):
    patch = _textured(20, 24, seed=4)
    computed = features(patch.double(), cell=4, orientations=9)
    assert computed.shape == (1, channels, 5, 6)
    np.testing.assert_allclose(computed[0].numpy(), reference(patch[0].double().numpy(), 4, 9), atol=1e-6)


def test_felzenszwalb_features_tell_an_edge_from_its_reverse_where_unsigned_hog_cannot():
    # a 45-degree ramp, rising and falling: the same unsigned histograms, opposite signed bins (45 and 225 degrees
    # lie between sensitive bins 1 and 2, and 10 and 11)
    ys, xs = torch.meshgrid(torch.arange(32.0), torch.arange(32.0), indexing="ij")
    rising = ((xs + ys) / 64).expand(1, 3, 32, 32)
    falling = 1 - rising
    up, down = (felzenszwalb_features(p, cell=4)[0, :, 2:-2, 2:-2].mean(dim=(1, 2)) for p in (rising, falling))
    assert up[:18].argmax() == 2 and down[:18].argmax() == 11
    assert up[[0, 3, 4, 5, 6, 7, 8, 9, 10, 11]].max() < 1e-6
    torch.testing.assert_close(up[18:27], down[18:27])
    torch.testing.assert_close(gradient_histogram_features(rising)[0, :9], gradient_histogram_features(falling)[0, :9])


def test_gradient_histogram_features_put_an_edge_in_its_orientation_bin():
    # a 45-degree ramp: the gradient points at 45 degrees, between bins 1 (30) and 2 (50), nearer bin 2
    ys, xs = torch.meshgrid(torch.arange(32.0), torch.arange(32.0), indexing="ij")
    ramp = ((xs + ys) / 64).expand(1, 3, 32, 32)
    histogram = gradient_histogram_features(ramp, cell=4)[0, :9, 2:-2, 2:-2].mean(dim=(1, 2))
    assert histogram.argmax() == 2 and histogram[1] > 0 and histogram[[0, 3, 4, 5, 6, 7, 8]].max() < 1e-6


def test_crop_windows_match_opencv_get_rect_sub_pix_without_resizing():
    frame = _textured(40, 50, seed=1)
    image = frame[0].permute(1, 2, 0).numpy()
    for cx, cy in [(20.3, 17.8), (4.0, 3.5), (47.2, 38.9)]:  # inside, and reaching over the border
        crop = crop_windows(frame, torch.tensor([[cx, cy]]), torch.tensor([[12.0, 10.0]]), (10, 12))
        # OpenCV's centre is in pixel-centre coordinates (pixel x at x), ours in area coordinates (x + 0.5)
        expected = cv2.getRectSubPix(image, (12, 10), (cx - 0.5, cy - 0.5))
        np.testing.assert_allclose(crop[0].permute(1, 2, 0).numpy(), expected, atol=2e-3)


@pytest.mark.parametrize("transform", ["fft", "matrix"])
def test_filter_learnt_on_a_sample_answers_it_with_the_label_and_a_shift_with_the_shifted_peak(transform):
    features = torch.randn(1, 10, 20, 24, generator=torch.Generator().manual_seed(0), dtype=torch.float64)
    window = torch.ones(20, 24, dtype=torch.float64)
    label = gaussian_label((20, 24), 1.5, dtype=torch.float64)
    numerator, denominator = learn_filter(features, torch.fft.rfft2(label), window, transform)
    response = filter_response(numerator, denominator, features, window, 1e-9, transform)
    np.testing.assert_allclose(response[0, 0].numpy(), torch.fft.fftshift(label).numpy(), atol=1e-6)
    for dy, dx in [(3, -5), (-7, 2), (0, 0)]:
        moved = filter_response(numerator, denominator, features.roll((dy, dx), dims=(2, 3)), window, 1e-3, transform)
        assert divmod(int(moved.flatten().argmax()), 24) == (10 + dy, 12 + dx)


def test_sample_response_is_bilinear_between_cells_and_zero_outside():
    values = torch.arange(12.0).view(1, 1, 3, 4)  # value = 4 i + j at cell (i, j)
    placed = TemplateResponse(values, torch.tensor([[10.0, 20.0]]), torch.tensor([[2.0, 5.0]]))
    # a box centred on cell (1, 2) (x = 10 + 2 * 2, y = 20 + 1 * 5), one between cells, one far outside
    boxes = torch.tensor([[[12.0, 23.0, 4.0, 4.0], [11.0, 25.5, 4.0, 4.0], [100.0, 100.0, 4.0, 4.0]]])
    sampled = sample_response(placed, boxes)[0]
    assert sampled.tolist() == pytest.approx([6.0, 0.5 * (6 + 10) * 0.5 + 0.5 * (5 + 9) * 0.5, 0.0])
    shifted = placed.shifted(torch.tensor([10.0, 20.0]))
    assert sample_response(shifted, boxes - torch.tensor([10.0, 20.0, 0, 0]))[0].tolist() == pytest.approx(sampled.tolist())


@pytest.mark.parametrize("transform", ["fft", "matrix"])
def test_filter_response_and_features_have_correct_gradients_in_float64(transform):
    generator = torch.Generator().manual_seed(4)
    features = torch.randn(1, 3, 6, 8, dtype=torch.float64, generator=generator, requires_grad=True)
    sample = torch.randn(1, 3, 6, 8, dtype=torch.float64, generator=generator)
    window = torch.hann_window(8, dtype=torch.float64)[None] * torch.hann_window(6, dtype=torch.float64)[:, None] + 0.1
    label = torch.fft.rfft2(gaussian_label((6, 8), 1.0, dtype=torch.float64))

    def respond(x):
        numerator, denominator = learn_filter(x, label, window, transform)
        return filter_response(numerator, denominator, sample, window, 1e-2, transform)

    assert torch.autograd.gradcheck(respond, (features,))
    if transform == "matrix":
        return
    patch = _textured(8, 8, seed=5).double().requires_grad_(True)
    assert torch.autograd.gradcheck(lambda p: gradient_histogram_features(p, cell=4), (patch,), atol=1e-5)
    assert torch.autograd.gradcheck(lambda p: felzenszwalb_features(p, cell=4), (patch,), atol=1e-5)


def _scene(shift: tuple[int, int] = (0, 0), zoom: float = 1.0) -> tuple[torch.Tensor, torch.Tensor]:
    """A textured background with a textured square target at (80, 60) (its centre), moved and zoomed."""
    frame = _textured(160, 200, seed=7) * 0.5
    target = _textured(40, 40, seed=8)
    side = round(40 * zoom)
    target = torch.nn.functional.interpolate(target, size=(side, side), mode="bilinear", align_corners=False)
    cx, cy = 80 + shift[0], 60 + shift[1]
    frame[..., cy - side // 2:cy - side // 2 + side, cx - side // 2:cx - side // 2 + side] = target
    return frame, torch.tensor([cx - side / 2, cy - side / 2, float(side), float(side)])


@pytest.mark.parametrize("features", ["hog", "fhog", "fhog_cn"])
def test_template_locates_the_moved_target_in_candidate_windows_and_judges_an_empty_window_unconfident(features):
    frame, box = _scene()
    template = CorrelationTemplate(TemplateConfig(features=features))
    template.fit(frame, box)
    near, _ = _scene(shift=(3, -2))  # the next frame, tracked from the first box: no history yet
    assert template.judge(template.respond(near, box)) and template.history[0] == 1
    moved, truth = _scene(shift=(70, 40))
    candidates = torch.stack([box, truth + torch.tensor([6.0, -5.0, 0, 0])])  # one emptied, one near the target
    found, response = template.locate(moved, candidates)
    assert (found - truth).abs().max() <= template.base_window[0] / template.cells[1] + 0.5  # within a cell
    assert template.judge(response, remember=False)
    _, empty = template.locate(moved, box[None])  # only the emptied place: no target there
    assert not template.judge(empty, remember=False)


@pytest.mark.parametrize("translation_frames", ["confident", "every"])
def test_a_response_on_the_window_spectrum_made_beforehand_is_the_response(translation_frames):
    # the tracker makes the window before an update of the models has ended: the spectrum is the window's
    # whatever the models, and the response on it is respond's own, bit for bit
    frame, box = _scene()
    template = CorrelationTemplate(TemplateConfig(features="fhog_cn", translation_frames=translation_frames))
    template.fit(frame, box)
    near, _ = _scene(shift=(3, -2))
    spectrum = template.window_spectrum(near, box)
    template.update(near, box + torch.tensor([1.0, 0.0, 0.0, 0.0]))  # the models change after it was made
    made, own = template.respond(near, box, spectrum=spectrum), template.respond(near, box)
    assert torch.equal(spectrum, template.window_spectrum(near, box))
    assert torch.equal(made.map, own.map) and torch.equal(made.origin, own.origin)
    assert (made.judged is None) == (translation_frames == "confident")
    assert made.judged is None or torch.equal(made.judged, own.judged)


def _template_run(transform: str, box: torch.Tensor) -> tuple:
    """A template's response, scale search and update with ``transform``, on the scene around ``box``."""
    frame, _ = _scene()
    template = CorrelationTemplate(TemplateConfig(features="fhog_cn", scales=5, transform=transform))
    template.fit(frame, box)
    near, _ = _scene(shift=(3, -2))
    response = template.respond(near, box)
    factor, peak = template.search_scale(zoomed(frame, (80.0, 60.0), 1.02), box)
    template.update(near, box)
    return template.cells, response.map, factor, peak, template.numerator, template.denominator


@pytest.mark.parametrize("transform", ["matrix", "by_side"])
def test_the_other_transforms_give_the_ffts_template_up_to_rounding(transform):
    _, box = _scene()  # a square box: a 38x38 grid, where by_side takes the matrices on both sides
    cells, fft_map, fft_factor, fft_peak, *fft_model = _template_run("fft", box)
    assert cells == (38, 38)
    _, map_, factor, peak, *model = _template_run(transform, box)
    torch.testing.assert_close(map_, fft_map, atol=1e-5 * float(fft_map.abs().max()), rtol=0)
    assert factor == pytest.approx(fft_factor, rel=1e-4) and peak == pytest.approx(fft_peak, rel=1e-4)
    for ours, theirs in zip(model, fft_model):
        torch.testing.assert_close(ours, theirs, atol=1e-5 * float(theirs.abs().max()), rtol=0)


def test_the_by_side_transform_is_the_ffts_template_bit_for_bit_where_the_fft_is_fast_on_both_sides():
    box = torch.tensor([64.0, 46.0, 32.0, 28.0])  # a 36x39 grid: 2^2 3^2 and 3 x 13
    fft, by_side = _template_run("fft", box), _template_run("by_side", box)
    assert fft[0] == (36, 39)
    assert fft[2:4] == by_side[2:4]
    for ours, theirs in zip(by_side[1:], fft[1:]):
        assert not isinstance(ours, torch.Tensor) or torch.equal(ours, theirs)


def test_judge_is_lmcf_rule_on_peak_and_apce_against_the_confident_frames_means():
    template = CorrelationTemplate(TemplateConfig(peak_ratio=0.7, apce_ratio=0.45))
    def single_peak(peak: float) -> TemplateResponse:  # one cell at `peak` over zeros: APCE = 100 cells
        values = torch.zeros(1, 1, 10, 10)
        values[0, 0, 5, 5] = peak
        return TemplateResponse(values, torch.zeros(1, 2), torch.ones(1, 2))

    one_peak = single_peak(1.0)
    assert average_peak_correlation_energy(one_peak.map).item() == pytest.approx(100.0)  # 1 / (1 / 100)
    assert template.judge(one_peak) and template.history.tolist() == [1.0, 1.0, 100.0]
    assert template.judge(single_peak(0.71))  # 0.71 >= 0.7 x 1 and APCE 100 >= 0.45 x 100
    assert not template.judge(single_peak(0.5))  # under 0.7 x the mean peak (0.855)
    flat = TemplateResponse(torch.full((1, 1, 10, 10), 0.9) + torch.eye(10)[None, None] * 0.1, torch.zeros(1, 2),
                            torch.ones(1, 2))
    assert average_peak_correlation_energy(flat.map).item() == pytest.approx(10.0)  # 0.01 / (10 x 0.01 / 100)
    assert not template.judge(flat)  # a high peak, but not one sharp peak: APCE 10 < 0.45 x 100
    assert template.history.tolist()[0] == 2.0  # the unconfident frames did not join the means


def test_judge_with_every_frame_in_the_history_trusts_a_steadily_weaker_response_again():
    def single_peak(peak: float) -> TemplateResponse:  # APCE 100 whatever the peak: only the peak decides
        values = torch.zeros(1, 1, 10, 10)
        values[0, 0, 5, 5] = peak
        return TemplateResponse(values, torch.zeros(1, 2), torch.ones(1, 2))

    confident_only = CorrelationTemplate(TemplateConfig(peak_ratio=0.7, history="confident"))
    every = CorrelationTemplate(TemplateConfig(peak_ratio=0.7, history="every"))
    for template in (confident_only, every):
        assert template.judge(single_peak(1.0))
    # a response at half the first one's peak; with every frame in the means, the k-th such frame is judged
    # against (1 + 0.5 (k - 1)) / k: k = 1: 0.7 x 1 > 0.5; k = 2: 0.7 x 0.75 = 0.525 > 0.5; k = 3: 0.7 x 2/3 < 0.5
    judged_every = [every.judge(single_peak(0.5)) for _ in range(6)]
    judged_confident = [confident_only.judge(single_peak(0.5)) for _ in range(6)]
    assert judged_every == [False, False, True, True, True, True]
    assert judged_confident == [False] * 6  # the means stay the first frame's: never trusted again
    assert every.history.tolist()[0] == 7.0 and confident_only.history.tolist()[0] == 1.0
    assert every.judge(single_peak(0.5), remember=False) and every.history.tolist()[0] == 7.0  # not joined


def test_judge_over_the_models_span_is_the_frames_mean_up_to_its_memory_then_a_running_mean():
    def single_peak(peak: float) -> TemplateResponse:  # APCE 100 whatever the peak: only the peak decides
        values = torch.zeros(1, 1, 10, 10)
        values[0, 0, 5, 5] = peak
        return TemplateResponse(values, torch.zeros(1, 2), torch.ones(1, 2))

    update, peaks = 0.25, [1.0] * 20 + [0.6] * 14  # a memory of 4 frames; the target's look changes at 21
    settings = dict(peak_ratio=0.7, history="every", update=update)
    clip = CorrelationTemplate(TemplateConfig(**settings))
    model = CorrelationTemplate(TemplateConfig(**settings, history_span="model"))
    judged_clip = [clip.judge(single_peak(peak)) for peak in peaks]
    judged_model = [model.judge(single_peak(peak)) for peak in peaks]
    # by hand: the mean of the frames so far while they are at most 4, then (1 - 0.25) x mean + 0.25 x peak
    mean, expected = None, []
    for count, peak in enumerate(peaks):
        expected.append(mean is None or peak >= 0.7 * mean)
        mean = peak if mean is None else (mean * count + peak) / (count + 1) if count < 4 else 0.75 * mean + 0.25 * peak
    assert judged_model == expected
    # the running mean after 1, 2 changed frames: 0.9, 0.825 (0.7 x 0.825 = 0.578 < 0.6): trusted from the third;
    # the clip's mean is still (20 + 0.6 (k - 1)) / (19 + k) at the k-th, trusted only from the 13th (k >= 12.1)
    assert judged_model[20:] == [False, False] + [True] * 12
    assert judged_clip[20:] == [False] * 12 + [True] * 2
    count, total, _ = model.history.tolist()
    assert count == len(peaks) and total / count == pytest.approx(mean)


@pytest.mark.parametrize("features", ["hog", "fhog", "fhog_cn"])
def test_template_scale_search_picks_the_zoom_of_the_scene(features):
    frame, box = _scene()
    template = CorrelationTemplate(TemplateConfig(scales=5, features=features))
    template.fit(frame, box)
    zooms = (1.02 ** 2, 1.02, 1.0, 1.02 ** -1, 1.02 ** -2)
    factors = [template.search_scale(zoomed(frame, (80.0, 60.0), zoom), box)[0] for zoom in zooms]
    if features == "hog":
        assert factors == pytest.approx(zooms, rel=1e-6)
    else:  # fHOG's four normalisations smooth its cells: the zoom is found within a step, in order
        assert all(abs(math.log(f / z)) <= math.log(1.02) + 1e-6 for f, z in zip(factors, zooms))
        assert factors == sorted(factors, reverse=True) and factors[0] > 1 > factors[-1]


def test_scale_penalty_and_damping_as_siamfc():
    frame, box = _scene()
    moved = zoomed(frame, (80.0, 60.0), 1.02 ** 2)
    plain = CorrelationTemplate(TemplateConfig(scales=5, features="hog"))
    plain.fit(frame, box)
    # each window's peak by hand, one window at a time
    exponents = [-2, -1, 0, 1, 2]
    peaks = [float(filter_response(plain.numerator, plain.denominator, plain._features(moved, box[None], 1.02 ** k),
                                   plain.window, plain.config.regularization).max()) for k in exponents]
    chosen = set()
    for penalty in (1.0, 0.999, 0.99, 0.9, 0.5):
        template = CorrelationTemplate(TemplateConfig(scales=5, features="hog", scale_penalty=penalty))
        template.fit(frame, box)
        scored = [peak * (1.0 if k == 0 else penalty) for k, peak in zip(exponents, peaks)]
        expected = exponents[max(range(5), key=scored.__getitem__)]
        factor, peak = template.search_scale(moved, box)
        assert factor == pytest.approx(1.02 ** expected, rel=1e-6) and peak == pytest.approx(peaks[expected + 2], rel=1e-5)
        chosen.add(expected)
    assert chosen >= {2, 0}  # the zoom is found without a penalty, and a strong enough one keeps the size
    damped = CorrelationTemplate(TemplateConfig(scales=5, features="hog", scale_damping=0.59))
    damped.fit(frame, box)
    assert damped.search_scale(moved, box)[0] == pytest.approx(1 + 0.59 * (1.02 ** 2 - 1), rel=1e-6)
    assert damped._searched is None  # the update crops the damped size's window itself


def test_parabola_vertex_by_hand():
    xs = torch.arange(7.0) - 3
    for vertex in (-0.45, -0.2, 0.0, 0.1, 0.49):
        curve = 2.0 - 3.0 * (xs - vertex) ** 2  # highest sample at x = 0, index 3
        assert parabola_vertex(curve, 3) == pytest.approx(vertex, abs=1e-6)
    # three points by hand: 1, 3, 2 -> the parabola 3 + 0.5 x - 1.5 x^2, vertex at 1/6
    assert parabola_vertex(torch.tensor([1.0, 3.0, 2.0]), 1) == pytest.approx(1 / 6)
    assert parabola_vertex(torch.tensor([3.0, 2.0, 1.0]), 0) == 0.0  # an end: nothing on one side
    assert parabola_vertex(torch.tensor([1.0, 2.0, 3.0]), 2) == 0.0
    assert parabola_vertex(torch.tensor([1.0, 1.0, 1.0]), 1) == 0.0  # flat: no vertex
    assert parabola_vertex(torch.tensor([2.0, 1.0, 2.0]), 1) == 0.0  # curving up: not a maximum


def _interpolated_and_stepped(frame, box, zoom_steps, penalty):
    """The scale search's size, in steps, with the parabola and without, and the one worked by hand: each
    window's peak found one window at a time, penalised as SiamFC, the parabola through the best three fitted by
    numpy (its best window's peak too)."""
    exponents = [-2, -1, 0, 1, 2]
    moved = zoomed(frame, (80.0, 60.0), 1.02 ** zoom_steps)
    settings = dict(scales=5, features="hog", scale_penalty=penalty)
    plain = CorrelationTemplate(TemplateConfig(**settings))
    plain.fit(frame, box)
    peaks = [float(filter_response(plain.numerator, plain.denominator, plain._features(moved, box[None], 1.02 ** k),
                                   plain.window, plain.config.regularization).max()) for k in exponents]
    scored = [peak * (1.0 if k == 0 else penalty) for k, peak in zip(exponents, peaks)]
    best = max(range(5), key=scored.__getitem__)
    by_hand = float(exponents[best])
    if 0 < best < 4:
        a, b, _ = np.polyfit([-1.0, 0.0, 1.0], scored[best - 1 : best + 2], 2)
        by_hand -= b / (2 * a)
    template = CorrelationTemplate(TemplateConfig(**settings, scale_interpolation="parabola"))
    template.fit(frame, box)
    factor, peak = template.search_scale(moved, box)
    assert peak == pytest.approx(peaks[best], rel=1e-5)  # the best window's peak
    assert template._searched is None or by_hand == round(by_hand)  # the update crops the size found's window
    return math.log(factor, 1.02), math.log(plain.search_scale(moved, box)[0], 1.02), by_hand


def test_scale_interpolation_moves_the_size_by_parts_of_a_step():
    frame, box = _scene()
    found, stepped = [], []
    for zoom_steps in np.arange(-1.0, 1.8, 0.25):
        interpolated, windows, by_hand = _interpolated_and_stepped(frame, box, float(zoom_steps), 1.0)
        assert interpolated == pytest.approx(by_hand, abs=1e-4)
        found.append(interpolated)
        stepped.append(windows)
    # the size follows the zoom in order, by parts of a step, where the windows alone jump by whole ones
    assert found == sorted(found) and found[-1] - found[0] > 2
    assert max(b - a for a, b in zip(found, found[1:])) < 0.5
    assert all(s == pytest.approx(round(s), abs=1e-6) for s in stepped) and round(stepped[-1] - stepped[0]) >= 2
    # with SiamFC's penalty the current window's neighbours count less: the size stays within half a step of
    # it where the windows alone keep it, and still moves with the zoom
    held = [_interpolated_and_stepped(frame, box, zoom_steps, 0.9745) for zoom_steps in (-1.0, 0.0, 1.0, 1.75)]
    assert all(interpolated == pytest.approx(by_hand, abs=1e-4) for interpolated, _, by_hand in held)
    assert all(windows == pytest.approx(0.0, abs=1e-6) for _, windows, _ in held)
    assert [round(interpolated, 2) for interpolated, _, _ in held] == sorted(round(i, 2) for i, _, _ in held)
    assert all(abs(interpolated) < 0.5 for interpolated, _, _ in held) and held[-1][0] - held[0][0] > 0.4


@pytest.mark.parametrize("update_window", ["found", "nearest"])
def test_an_update_between_the_steps_learns_on_the_size_founds_window_or_the_nearest_searched(update_window,
                                                                                               monkeypatch):
    frame, box = _scene()
    moved = zoomed(frame, (80.0, 60.0), 1.02 ** 0.6)  # 0.6 of a step larger: the size found lies between two
    settings = dict(scales=5, features="hog", scale_interpolation="parabola", update=0.25,
                    update_window=update_window)
    template = CorrelationTemplate(TemplateConfig(**settings))
    template.fit(frame, box)
    numerator, denominator = template.numerator.clone(), template.denominator.clone()
    factor, _ = template.search_scale(moved, box)
    steps = math.log(factor, 1.02)
    assert 0.0 < steps < 1.5 and abs(steps - round(steps)) > 0.05  # larger, and between two windows' sizes
    found = resize_boxes(box, factor)
    nearest = 1.02 ** round(steps)  # the searched window nearest the size found, cropped by hand
    learnt_at = (found[None], 1.0) if update_window == "found" else (box[None], nearest)
    expected = learn_filter(template._features(moved, *learnt_at), template.label, template.window)
    crops = []
    monkeypatch.setattr(template, "_features", lambda *args: crops.append(args) or CorrelationTemplate._features(
        template, *args))
    template.update(moved, found)
    assert len(crops) == (1 if update_window == "found" else 0)  # the nearest window's spectrum is the search's
    torch.testing.assert_close(template.numerator, 0.75 * numerator + 0.25 * expected[0])
    torch.testing.assert_close(template.denominator, 0.75 * denominator + 0.25 * expected[1])
    # a box elsewhere does not take the searched window's spectrum
    template.search_scale(moved, box)
    crops.clear()
    template.update(moved, found + torch.tensor([6.0, 0.0, 0.0, 0.0]))
    assert len(crops) == 1


def test_the_scale_penalty_lowers_peaks_of_either_sign():
    # by hand: current window 2; the others' positive peaks times 0.8, their negative ones divided by 0.8
    peaks = torch.tensor([-0.4, -0.1, -0.12, 0.2, 0.05])
    current = torch.tensor([False, False, True, False, False])
    penalized = _penalized_peaks(peaks, current, 0.8)
    assert torch.allclose(penalized, torch.tensor([-0.5, -0.125, -0.12, 0.16, 0.04]))
    # all negative: multiplying by the penalty would raise the others' (-0.1 -> -0.08 beats -0.09) and move
    # the size; dividing keeps the current window
    negative = torch.tensor([-0.3, -0.1, -0.09, -0.2, -0.5])
    assert int(_penalized_peaks(negative, current, 0.8).argmax()) == 2
    assert int((negative * torch.where(current, 1.0, 0.8)).argmax()) == 1
    assert torch.equal(_penalized_peaks(peaks, current, 1.0), peaks)  # no penalty: the plain argmax


def test_template_update_is_a_running_mean_of_numerator_and_denominator():
    frame, box = _scene()
    template = CorrelationTemplate(TemplateConfig(update=0.25))
    template.fit(frame, box)
    numerator, denominator = template.numerator.clone(), template.denominator.clone()
    other, other_box = _scene(shift=(10, 5))
    template.update(other, other_box)
    new_numerator, new_denominator = learn_filter(template._features(other, other_box[None], 1.0), template.label,
                                                  template.window)
    assert torch.allclose(template.numerator, 0.75 * numerator + 0.25 * new_numerator)
    assert torch.allclose(template.denominator, 0.75 * denominator + 0.25 * new_denominator)
    # a doubted frame teaches only a translation filter (translation_frames: every), which this one has not
    numerator, denominator = template.numerator.clone(), template.denominator.clone()
    template.update(frame, box, confident=False)
    assert template.translation is None and template.respond(other, other_box).judged is None
    assert torch.equal(template.numerator, numerator) and torch.equal(template.denominator, denominator)


def test_sparse_update_learns_on_every_kth_confident_frame_at_the_rate_of_k_frames():
    # ECO's sparse update, update_every 3 at rate 1/4: two confident frames and a doubted one change nothing, the
    # third confident frame is blended in at 1 - (3/4)^3 = 37/64, what three updates by its own filter would give
    frame, box = _scene()
    template = CorrelationTemplate(TemplateConfig(update=0.25, update_every=3))
    template.fit(frame, box)
    numerator, denominator = template.numerator.clone(), template.denominator.clone()
    for step, confident in enumerate([True, False, True]):
        image, at = _scene(shift=(3 * step + 2, step))
        template.update(image, at, confident=confident)
        assert torch.equal(template.numerator, numerator) and torch.equal(template.denominator, denominator)
    assert template.unlearnt == 2
    last, last_box = _scene(shift=(10, 5))
    template.update(last, last_box)
    new = learn_filter(template._features(last, last_box[None], 1.0), template.label, template.window)
    kept = (numerator, denominator)
    for _ in range(3):
        kept = tuple(0.75 * old + 0.25 * part for old, part in zip(kept, new))
    for got, before, learnt, thrice in zip((template.numerator, template.denominator), (numerator, denominator),
                                           new, kept):
        assert torch.allclose(got, 27 / 64 * before + 37 / 64 * learnt)
        assert torch.allclose(got, thrice)
    assert template.unlearnt == 0
    template.fit(frame, box)  # a new object starts its count afresh
    assert template.unlearnt == 0
    assert sparse_rate(0.25, 1) == 0.25 and sparse_rate(0.25, 3) == 37 / 64
    with pytest.raises(ValueError, match="frames: expected >= 1, got 0"):
        sparse_rate(0.25, 0)


def test_sparse_update_is_refused_beside_the_translation_filter():
    from saltorch.config import ConfigError, load_config

    with pytest.raises(ConfigError, match="template.update_every: got 6 with template.translation_frames every"):
        load_config("ablations/target_aware_sparse_update", ["template.translation_frames=every"])
    assert load_config("ablations/target_aware_sparse_update").template.update_every == 6


def test_translation_filter_learns_every_frame_and_the_judging_filter_the_confident_ones_alone():
    # LCT's two filters, each checked against its running mean worked out from learn_filter frame by frame
    frame, box = _scene()
    template = CorrelationTemplate(TemplateConfig(update=0.25, translation_frames="every"))
    template.fit(frame, box)
    def learnt(image, at):
        return learn_filter(template._features(image, at[None], 1.0), template.label, template.window)

    kept = translation = learnt(frame, box)
    for step, confident in enumerate([True, False, False, True]):
        image, at = _scene(shift=(4 * step + 3, -2 * step))
        template.update(image, at, confident=confident)
        new = learnt(image, at)
        translation = tuple(0.75 * old + 0.25 * part for old, part in zip(translation, new))
        if confident:
            kept = tuple(0.75 * old + 0.25 * part for old, part in zip(kept, new))
    for got, want in zip((template.numerator, template.denominator), kept):
        assert torch.allclose(got, want, rtol=1e-5, atol=1e-6)
    for got, want in zip(template.translation, translation):
        assert torch.allclose(got, want, rtol=1e-5, atol=1e-6)
    assert not torch.allclose(template.translation[0], template.numerator)  # two frames apart

    # the particle score reads the translation filter's response, LMCF's test the judging filter's, one window
    near, _ = _scene(shift=(5, 1))
    response = template.respond(near, box)
    features = template._features(near, box[None], 1.0)
    by_translation = filter_response(*template.translation, features, template.window, 1e-3)
    by_judging = filter_response(template.numerator, template.denominator, features, template.window, 1e-3)
    assert torch.allclose(response.map, by_translation, atol=1e-6)
    assert torch.allclose(response.judged, by_judging, atol=1e-6)
    history = template.history.clone()
    template.judge(response)
    assert template.history[1] - history[1] == pytest.approx(float(by_judging.max()), rel=1e-6)
    assert torch.equal(response.shifted(torch.tensor([2.0, 3.0])).judged, response.judged)


def test_translation_filter_needs_the_unconstrained_filter():
    from saltorch.config import ConfigError, load_config

    with pytest.raises(ConfigError, match="template.translation_frames: got every with template.reliability box"):
        load_config("ablations/target_aware_translation_filter", ["template.reliability=box"])
    assert load_config("ablations/target_aware_translation_filter").template.translation_frames == "every"


def test_context_adds_the_four_neighbouring_windows_energy_to_the_denominator():
    # CACF's closed form with Staple's denominator: sum_c |X_c|^2 + weight * sum_j sum_c |X_j,c|^2, the windows
    # X_j one box height above and below and one box width left and right (worked out here window by window)
    frame, box = _scene()
    plain = CorrelationTemplate(TemplateConfig(features="fhog_cn"))
    plain.fit(frame, box)
    aware = CorrelationTemplate(TemplateConfig(features="fhog_cn", context_weight=0.5))
    aware.fit(frame, box)
    x, y, w, h = box.tolist()
    beside = [(x, y - h), (x - w, y), (x, y + h), (x + w, y)]
    energy = sum(learn_filter(plain._features(frame, torch.tensor([[bx, by, w, h]]), 1.0), plain.label,
                              plain.window)[1] for bx, by in beside)
    assert torch.equal(aware.numerator, plain.numerator)
    assert torch.allclose(aware.denominator, plain.denominator + 0.5 * energy, rtol=1e-5)
    # an update blends in the frame's filter with its own context, at the same rate
    moved, moved_box = _scene(shift=(2, 1))
    context_free = plain.denominator.clone()
    plain.update(moved, moved_box)
    aware_before = aware.denominator.clone()
    aware.update(moved, moved_box)
    frame_energy = sum(learn_filter(plain._features(moved, (moved_box + torch.tensor([dx, dy, 0, 0]))[None], 1.0),
                                    plain.label, plain.window)[1]
                       for dx, dy in [(0, -h), (-w, 0), (0, h), (w, 0)])
    learnt_plain = (plain.denominator - 0.99 * context_free) / 0.01
    expected = 0.99 * aware_before + 0.01 * (learnt_plain + 0.5 * frame_energy)
    assert torch.allclose(aware.denominator, expected, rtol=1e-4)


def test_context_answers_less_on_what_stands_beside_the_target():
    # CACF's objective: the response over the four context windows (their energy, against the target's own
    # peak squared) is what the context term lowers
    frame, box = _scene()
    frame[..., 40:80, 100:140] = _textured(40, 40, seed=9)  # another textured square, one box width to the right
    x, y, w, h = box.tolist()
    answers = {}
    for weight in (0.0, 0.5):
        template = CorrelationTemplate(TemplateConfig(features="fhog_cn", context_weight=weight))
        template.fit(frame, box)
        peak = float(template.respond(frame, box).map.max())
        beside = sum(float((template.respond(frame, box + torch.tensor([dx, dy, 0.0, 0.0])).map ** 2).sum())
                     for dx, dy in [(0, -h), (-w, 0), (0, h), (w, 0)])
        answers[weight] = beside / peak ** 2
    assert answers[0.5] < 0.95 * answers[0.0]


def test_context_needs_the_unconstrained_filter_and_is_not_in_the_twin():
    from saltorch.config import ConfigError, load_config
    from saltorch.tracking.learning import LearnableTracker

    with pytest.raises(ConfigError, match="template.context_weight: got a context with template.reliability 'box'"):
        load_config("ablations/target_aware_context", ["template.reliability=box"])
    config = load_config("ablations/target_aware_context")
    assert config.template.context_weight == 0.5
    with pytest.raises(ValueError, match="template.context_weight: CACF's context windows are not in the twin"):
        LearnableTracker(config)
    template = CorrelationTemplate(TemplateConfig())
    denominator = torch.ones(1, 1, 4, 3)
    assert template._with_context(torch.zeros(1, 3, 8, 8), torch.tensor([1.0, 1.0, 4.0, 4.0]), denominator) is denominator


def test_smooth_size_is_the_nearest_five_smooth_integer():
    def smooth(n):
        for prime in (2, 3, 5):
            while n % prime == 0:
                n //= prime
        return n == 1

    smooth_numbers = [n for n in range(1, 400) if smooth(n)]
    for length in [0.3, 1.0, 6.5, 7.0, 36.9, 37.0, 37.5, 41.2, 43.0, 47.0, 97.0, 299.6]:
        # brute force: the nearest, the larger of two as near
        expected = min(smooth_numbers, key=lambda n: (abs(n - length), -n))
        assert smooth_size(length) == expected, length
    with pytest.raises(ValueError, match="length"):
        smooth_size(0.0)


def test_smooth_grid_gives_fast_fft_sides_and_still_locates_the_target():
    frame, box = _scene()  # a 40 px square: an 80 px window on a grid of 150 / 4 = 37.5 cells a side
    moved, truth = _scene(shift=(5, -3))
    cells = {}
    for smooth_grid in (False, True):
        template = CorrelationTemplate(TemplateConfig(features="fhog", smooth_grid=smooth_grid))
        template.fit(frame, box)
        cells[smooth_grid] = template.cells
        found, _ = template.locate(moved, box[None])
        assert (found - truth).abs().max() <= template.base_window[0] / template.cells[1] + 0.5  # within a cell
    assert cells == {False: (38, 38), True: (36, 36)}  # round(37.5) = 38 = 2 x 19; 36 = 2^2 3^2


def test_peak_proposals_sit_on_the_responses_peak_and_spread_by_the_box():
    from saltorch.tracking.template import peak_proposals

    values = torch.rand(2, 1, 6, 8, generator=torch.Generator().manual_seed(1))
    values[0, 0, 4, 1], values[1, 0, 0, 7] = 2.0, 2.0
    response = TemplateResponse(values, torch.tensor([[5.0, 7.0], [0.0, 0.0]]), torch.tensor([[2.0, 3.0], [1.0, 1.0]]))
    boxes = torch.tensor([[0.0, 0.0, 20.0, 10.0], [3.0, 3.0, 4.0, 8.0]])
    drawn = peak_proposals(response, boxes, 4000, 0.1, torch.Generator().manual_seed(0))
    assert drawn.shape == (2, 4000, 4) and torch.equal(drawn[..., 2:], boxes[:, None, 2:].expand(-1, 4000, -1))
    centers = drawn[..., :2] + drawn[..., 2:] / 2
    peaks = torch.tensor([[5.0 + 1 * 2.0, 7.0 + 4 * 3.0], [7.0, 0.0]])  # origin + (column, row) * step
    assert torch.allclose(centers[:, 0], peaks)
    spread = centers[:, 1:].std(dim=1)
    assert torch.allclose(spread, 0.1 * boxes[:, 2:], rtol=0.05)
    assert torch.allclose(centers[:, 1:].mean(dim=1), peaks, atol=0.1 * boxes[:, 2:].max() * 0.1)


def _admm_as_opencv_writes_it(features: np.ndarray, label: np.ndarray, mask: np.ndarray, iterations: int) -> np.ndarray:
    """OpenCV's TrackerCSRT filter (ParallelCreateCSRFilter), channel by channel on full complex spectra in
    numpy: ``features`` ``(C, h, w)``, ``label`` and ``mask`` ``(h, w)``; the filter's spectra ``H`` ``(C, h, w)``
    (the response on ``Z`` is ``ifft2(Z conj(H))``)."""
    filters = []
    big_y = np.fft.fft2(label)
    for channel in features:
        big_f = np.fft.fft2(channel)
        mu, beta, mu_max, lam = 5.0, 3.0, 20.0, 0.05
        sxy, sxx = big_f * np.conj(big_y), big_f * np.conj(big_f)
        h = np.fft.fft2(np.real(np.fft.ifft2(sxy / (sxx + lam))) * mask)
        lagrange = np.zeros_like(h)
        for _ in range(iterations):
            g = (sxy + mu * h - lagrange) / (sxx + mu)
            h = np.fft.fft2(np.real(np.fft.ifft2(mu * g + lagrange)) * mask / (lam + mu))
            lagrange = lagrange + mu * (g - h)
            mu = min(mu_max, beta * mu)
        filters.append(h)
    return np.stack(filters)


@pytest.mark.parametrize("iterations", [0, 1, 4])
def test_constrained_filter_is_opencvs_admm_channel_by_channel(iterations):
    generator = torch.Generator().manual_seed(11)
    features = torch.randn(1, 3, 10, 12, dtype=torch.float64, generator=generator)
    label = gaussian_label((10, 12), 1.2, dtype=torch.float64)
    mask = torch.zeros(1, 1, 10, 12, dtype=torch.float64)
    mask[..., 3:8, 2:9] = 1.0
    conj_filter = constrained_filter(torch.fft.rfft2(features), torch.fft.rfft2(label), mask, iterations)
    expected = _admm_as_opencv_writes_it(features[0].numpy(), label.numpy(), mask[0, 0].numpy(), iterations)
    assert np.allclose(conj_filter[0].conj().numpy(), expected[..., : 12 // 2 + 1], atol=1e-10)
    spatial = torch.fft.irfft2(conj_filter.conj(), s=(10, 12))
    assert spatial[..., mask[0, 0] == 0].abs().max() < 1e-12  # the support is the mask's


def test_constrained_filter_with_the_whole_window_and_no_steps_is_each_channels_closed_form():
    generator = torch.Generator().manual_seed(12)
    spectrum = torch.fft.rfft2(torch.randn(2, 4, 8, 10, dtype=torch.float64, generator=generator))
    label = torch.fft.rfft2(gaussian_label((8, 10), 1.0, dtype=torch.float64))
    conj_filter = constrained_filter(spectrum, label, torch.ones(2, 1, 8, 10, dtype=torch.float64), 0)
    assert torch.allclose(conj_filter, label * spectrum.conj() / (spectrum.abs() ** 2 + 0.05))


def test_constrained_filter_and_channel_reliability_have_correct_gradients_in_float64():
    generator = torch.Generator().manual_seed(13)
    features = torch.randn(1, 2, 6, 8, dtype=torch.float64, generator=generator, requires_grad=True)
    label = torch.fft.rfft2(gaussian_label((6, 8), 1.0, dtype=torch.float64))
    mask = torch.zeros(1, 1, 6, 8, dtype=torch.float64)
    mask[..., 1:5, 2:7] = 1.0
    sample = torch.randn(1, 2, 6, 8, dtype=torch.float64, generator=generator)

    def respond(x):
        conj_filter = constrained_filter(torch.fft.rfft2(x), label, mask, 4)
        return filter_response(conj_filter, None, sample, torch.ones(6, 8, dtype=torch.float64), 0.0)

    assert torch.autograd.gradcheck(respond, (features,))
    assert torch.autograd.gradcheck(
        lambda x: channel_reliability(torch.fft.rfft2(x), constrained_filter(torch.fft.rfft2(x), label, mask, 2), (6, 8)),
        (features,))


def test_channel_reliability_is_each_channels_own_peak_over_their_sum():
    generator = torch.Generator().manual_seed(14)
    x = torch.randn(1, 5, 8, 9, dtype=torch.float64, generator=generator)  # an odd width, as template grids have
    h = torch.randn(1, 5, 8, 9, dtype=torch.float64, generator=generator)
    spectrum, conj_filter = torch.fft.rfft2(x), torch.fft.rfft2(h).conj()
    weights = channel_reliability(spectrum, conj_filter, (8, 9))
    peaks = []
    for c in range(5):  # each channel's circular correlation sum_i h(i) x(i + d) written out, clipped at 0
        response = [sum(float(h[0, c, i, j] * x[0, c, (i + dy) % 8, (j + dx) % 9]) for i in range(8) for j in range(9))
                    for dy in range(8) for dx in range(9)]
        peaks.append(max(max(response), 0.0))
    assert np.allclose(weights[0].numpy(), np.array(peaks) / sum(peaks))
    flat = channel_reliability(spectrum, torch.zeros_like(conj_filter), (8, 9))  # no channel answers: all alike
    assert torch.allclose(flat, torch.full_like(flat, 0.2))


def test_location_prior_and_box_cells_worked_by_hand():
    prior = location_prior((9, 9), (4.0, 4.0), dtype=torch.float64)
    radius_squared = (0.5 * 4 * math.sqrt(2) + 1) ** 2  # 14.66 cells^2
    assert prior[4, 4] == pytest.approx(0.9)  # the middle, 1 clipped to 0.9
    assert prior[4, 6] == pytest.approx(1 - 4 / radius_squared)  # two cells right: 0.727
    assert prior[0, 0] == pytest.approx(0.5) and prior.min() >= 0.5
    cells = box_cells((8, 10), (4.0, 2.0))  # 4 wide, 2 high, in the middle of 8 rows and 10 columns
    assert cells.sum() == 8 and cells[3:5, 3:7].all()
    assert box_cells((7, 7), (0.2, 0.2)).sum() == 1  # a box under a cell keeps the middle one


def test_reliability_mask_smooths_speckle_away_and_falls_back_to_the_box_when_nothing_is_found():
    prior = torch.full((12, 12), 0.5)  # no prior: the posterior is the map
    fallback = box_cells((12, 12), (4.0, 4.0))
    probability = torch.full((1, 1, 12, 12), 0.1)
    probability[..., 3:9, 3:9] = 0.9
    probability[..., 10, 1] = 0.95  # one stray cell of the object's colour
    colours = torch.full((1, 3, 12, 12), 0.5)  # flat colours: every contrast weight 1
    # the stray cell's margin |1 - 2 x 0.95| = 0.9 is under its boundary's cut, 0.25 (4 + 4 / sqrt(2)) = 1.71
    smoothed = reliability_mask(probability, colours, prior, fallback, smoothing=0.25)
    thresholded = reliability_mask(probability, colours, prior, fallback, smoothing=0.0)
    square = torch.nn.functional.max_pool2d((probability > 0.5).float(), (3, 1), stride=1, padding=(1, 0))
    square = torch.maximum(square, torch.nn.functional.max_pool2d((probability > 0.5).float(), (1, 3), stride=1,
                                                                  padding=(0, 1)))
    assert torch.equal(thresholded, square)  # the posterior over 0.5, dilated by a 4-neighbour rim
    assert thresholded[0, 0, 10, 1] == 1 and smoothed[0, 0, 10, 1] == 0
    assert torch.equal(smoothed[..., :9, 3:], square[..., :9, 3:])  # the square and its rim as they were
    nothing = reliability_mask(torch.zeros(1, 1, 12, 12), colours, prior, fallback)
    dilated = torch.nn.functional.max_pool2d(fallback[None, None], 3, stride=1, padding=1)
    assert nothing.sum() == fallback.sum() + 4 * 4 and (nothing <= dilated).all()  # the box and its 4-rim


@pytest.mark.parametrize("reliability", ["box", "map"])
def test_constrained_template_locates_the_moved_target_and_updates_its_filter_and_weights_as_running_means(reliability):
    frame, box = _scene()
    config = TemplateConfig(features="fhog_cn", reliability=reliability, channel_weights=True, update=0.25)
    template = CorrelationTemplate(config)
    probability = torch.zeros(1, 1, *frame.shape[-2:])
    x, y, w, h = box.int().tolist()
    probability[..., y:y + h, x:x + w] = 0.9  # the object's map: its square
    template.fit(frame, box, probability)
    assert template.denominator is None and template.channel_weights.sum() == pytest.approx(1.0)
    moved, truth = _scene(shift=(5, -4))
    found, response = template.locate(moved, box[None])
    assert (found - truth).abs().max() <= template.base_window[0] / template.cells[1] + 0.5  # within a cell
    before, weights = template.filter.clone(), template.channel_weights.clone()
    template.update(moved, truth, probability.roll((-4, 5), dims=(2, 3)))
    spectrum = torch.fft.rfft2(template._features(moved, truth[None], 1.0) * template.window)
    mask = template._reliable_cells(moved, truth[None], probability.roll((-4, 5), dims=(2, 3)))
    learnt = constrained_filter(spectrum, template.label, mask, config.admm_iterations)
    assert torch.allclose(template.filter, 0.75 * before + 0.25 * learnt, atol=1e-6)
    blended = 0.75 * weights + 0.25 * channel_reliability(spectrum, learnt, template.cells)[..., None, None]
    assert torch.allclose(template.channel_weights, blended / blended.sum(), atol=1e-6)
    assert torch.allclose(template.numerator, template.filter * template.channel_weights)
    if reliability == "map":  # the mask follows the map: the square's cells and a rim, not the whole window
        assert 0 < mask.sum() < 0.5 * mask.numel()


def test_channel_weights_need_the_constrained_filter_and_a_bad_reliability_is_named():
    from saltorch.config import ConfigError, load_config

    with pytest.raises(ConfigError, match="template.channel_weights: got true with template.reliability none"):
        load_config("target_aware", ["template.channel_weights=true"])
    with pytest.raises(ConfigError, match="template.reliability"):
        load_config("target_aware", ["template.reliability=segmentation"])
    assert load_config("ablations/target_aware_reliability_map").template.reliability == "map"


def test_mode_moves_match_a_search_of_each_particles_neighbourhood_by_hand():
    from saltorch.tracking.template import move_to_modes

    generator = torch.Generator().manual_seed(2)
    values = torch.rand(2, 1, 9, 11, generator=generator)  # no ties
    response = TemplateResponse(values, torch.tensor([[5.0, 7.0], [-3.0, 2.0]]), torch.tensor([[2.0, 3.0], [4.0, 4.0]]))
    boxes = torch.tensor([[10.0, 12.0, 6.0, 6.0], [0.0, 0.0, 8.0, 16.0]])
    particles = torch.cat([torch.rand(2, 300, 2, generator=generator) * 60 - 10, boxes[:, None, 2:].expand(2, 300, 2)],
                          dim=-1)
    for reach in (0.2, 0.5, 1.5):
        moved = move_to_modes(response, particles, boxes, reach)
        for b in range(2):
            step, origin = response.step[b], response.origin[b]
            radius = max(1, round(reach * float(boxes[b, 2:].mean()) / float(step.mean())))
            for n in range(300):
                center = particles[b, n, :2] + particles[b, n, 2:] / 2
                column, row = (int(v) for v in ((center - origin) / step).round())
                expected = particles[b, n].clone()
                if 0 <= column < 11 and 0 <= row < 9:
                    best, where = -1.0, None
                    for r in range(max(0, row - radius), min(9, row + radius + 1)):
                        for c in range(max(0, column - radius), min(11, column + radius + 1)):
                            if values[b, 0, r, c] > best:
                                best, where = float(values[b, 0, r, c]), (c, r)
                    expected[:2] += torch.tensor([where[0] - column, where[1] - row]) * step
                assert torch.allclose(moved[b, n], expected), (reach, b, n)
    assert torch.equal(moved[..., 2:], particles[..., 2:])  # sizes unchanged
