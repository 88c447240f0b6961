import math

import pytest
import torch

from saltorch.config import LikelihoodConfig
from saltorch.errors import ConfigError
from saltorch.saliency.features.histogram import chi_square_distance, integral_histogram, quantize_field
from saltorch.saliency.features.integral import integral_image
from saltorch.saliency.fusion import fuse_maps
from saltorch.tracking import likelihood as likelihood_module
from saltorch.tracking.likelihood import (
    PARTICLE_WEIGHTS,
    BoxScorer,
    RegionScorer,
    ScoreTables,
    band_boxes,
    box_histograms,
    color_integral_histogram,
    compact_color_integral_histogram,
    joint_color_bins,
    displacement,
    edge_map,
    log_weights_exponential,
    log_weights_product,
    fused_square_coefficients,
    fused_square_integrals,
    object_contrast,
    object_description,
    particle_log_likelihood,
    spatial_coherence,
    temporal_coherence,
)


def likelihood(**keys) -> LikelihoodConfig:
    """The likelihood section with the gains named as in the paper (a, b, beta1, beta2)."""
    names = {"a": "object_gain", "b": "spatial_gain", "beta1": "displacement_gain", "beta2": "histogram_gain"}
    return LikelihoodConfig(**{names.get(key, key): value for key, value in keys.items()})


def test_object_description_eq12():
    saliency = torch.zeros(1, 1, 20, 20)
    saliency[..., 5:10, 5:10] = 0.5
    boxes = torch.tensor([[[5.0, 5.0, 5.0, 5.0], [5.0, 5.0, 10.0, 10.0], [15.0, 15.0, 5.0, 5.0]]])
    scores = object_description(integral_image(saliency**2), boxes)
    assert torch.allclose(scores, torch.tensor([[0.25, 0.0625, 0.0]], dtype=torch.float64))


def test_fused_square_tables_give_eq12_of_the_fused_map_for_any_weights():
    # against the fused map built and squared pixel by pixel (fuse_maps: normalised to [0, 1] per frame),
    # a flat frame (F = 0) included, boxes partly outside the frame included
    generator = torch.Generator().manual_seed(5)
    maps = torch.rand(3, 3, 12, 15, generator=generator, dtype=torch.float64)
    maps[2] = 0.4  # flat: fuse_maps gives zeros
    boxes = torch.rand(3, 20, 4, generator=generator, dtype=torch.float64) * torch.tensor([16.0, 13.0, 9.0, 8.0])
    tables = fused_square_integrals(maps)
    for weights in ([0.3, 0.45, 0.25], [1.0, 0.0, 0.0], [2.0, 1.0, 1.0]):
        weights = torch.tensor(weights, dtype=torch.float64)
        fused = fuse_maps(maps, weights)
        expected = object_description(integral_image(fused ** 2), boxes)
        got = object_description(tables, boxes, weights=fused_square_coefficients(maps, weights))
        assert torch.allclose(got, expected, atol=1e-10), (got - expected).abs().max()
        assert torch.equal(got[2], torch.zeros_like(got[2]))
    weights = torch.tensor([0.3, 0.45, 0.25], dtype=torch.float64, requires_grad=True)
    assert torch.autograd.gradcheck(
        lambda w: object_description(tables[:2], boxes[:2], weights=fused_square_coefficients(maps[:2], w)), (weights,))


def test_object_description_gradcheck():
    maps = torch.rand(1, 1, 8, 9, dtype=torch.float64, requires_grad=True)
    boxes = torch.tensor([[[1.3, 2.2, 3.4, 4.1], [0.6, 0.7, 6.2, 5.1]]], dtype=torch.float64, requires_grad=True)
    assert torch.autograd.gradcheck(lambda m, b: object_description(integral_image(m**2), b), (maps, boxes))


def test_object_description_shape_errors():
    with pytest.raises(ValueError, match="squared_integral"):
        object_description(integral_image(torch.rand(2, 3, 5, 5)), torch.zeros(2, 3, 4))


# -- brute-force references ------------------------------------------------------------------------------
def _pixel_mask(height, width, x0, y0, x1, y1):
    """Pixels of the integer rectangle [x0, x1) x [y0, y1) inside the frame, as a bool (H, W) mask."""
    mask = torch.zeros(height, width, dtype=torch.bool)
    mask[max(y0, 0) : max(min(y1, height), 0), max(x0, 0) : max(min(x1, width), 0)] = True
    return mask


def _band_reference(edges, box, d, inside_only):
    """Mean of ``edges (H, W)`` over the ring between ``box`` grown and shrunk by the integer ``d``, by masks."""
    height, width = edges.shape
    x, y, w, h = box
    outer = _pixel_mask(height, width, x - d, y - d, x + w + d, y + h + d)
    inner = _pixel_mask(height, width, x + d, y + d, x + w - d, y + h - d)
    ring = outer & ~inner
    area = ring.sum().item() if inside_only else (w + 2 * d) * (h + 2 * d) - max(w - 2 * d, 0) * max(h - 2 * d, 0)
    return edges[ring].sum().item() / max(area, 1.0)


INTEGER_BOXES = [(3, 4, 10, 8), (0, 0, 6, 6), (-3, 5, 8, 9), (14, 10, 9, 9), (5, 2, 3, 12), (20, 0, 10, 10)]


@pytest.mark.parametrize("inside_only", [False, True])
@pytest.mark.parametrize("d", [1, 2])
def test_spatial_coherence_band_in_pixels_matches_brute_force(d, inside_only):
    generator = torch.Generator().manual_seed(0)
    edges = torch.rand(2, 1, 18, 22, generator=generator, dtype=torch.float64)
    boxes = torch.tensor([INTEGER_BOXES, INTEGER_BOXES[::-1]], dtype=torch.float64)
    scores = spatial_coherence(integral_image(edges), boxes, band=float(d), inside_only=inside_only)
    for b in range(2):
        for i, box in enumerate(boxes[b].long().tolist()):
            # the band is capped at min(w, h) / 2 (here only the 3-pixel-wide box with d = 2: d = 1.5)
            if 2 * d > min(box[2:]):
                continue
            expected = _band_reference(edges[b, 0], box, d, inside_only)
            assert scores[b, i].item() == pytest.approx(expected, abs=1e-9), (b, box)


def test_spatial_coherence_band_as_fraction_matches_brute_force():
    edges = torch.rand(1, 1, 30, 40, generator=torch.Generator().manual_seed(1), dtype=torch.float64)
    boxes = [(5, 5, 20, 10), (10, 2, 10, 20), (30, 20, 20, 20)]  # 0.1 * min(w, h) = 1, 1, 2 pixels
    scores = spatial_coherence(integral_image(edges), torch.tensor([boxes], dtype=torch.float64), 0.1, "fraction")
    for i, box in enumerate(boxes):
        d = round(0.1 * min(box[2:]))
        assert scores[0, i].item() == pytest.approx(_band_reference(edges[0, 0], box, d, False), abs=1e-9)


def test_band_boxes_definition():
    boxes = torch.tensor([[10.0, 20.0, 30.0, 40.0], [0.0, 0.0, 3.0, 8.0]])
    outer, inner = band_boxes(boxes, 2.0)
    assert outer.tolist() == [[8.0, 18.0, 34.0, 44.0], [-1.5, -1.5, 6.0, 11.0]]  # d capped at min(w, h) / 2
    assert inner.tolist() == [[12.0, 22.0, 26.0, 36.0], [1.5, 1.5, 0.0, 5.0]]
    outer, inner = band_boxes(boxes[:1], 0.1, "fraction")  # d = 0.1 * 30 = 3
    assert torch.allclose(outer, torch.tensor([[7.0, 17.0, 36.0, 46.0]]))
    assert torch.allclose(inner, torch.tensor([[13.0, 23.0, 24.0, 34.0]]))


def test_spatial_coherence_prefers_the_box_on_the_object_edges():
    frames = torch.full((1, 3, 96, 128), 0.2)
    frames[..., 30:70, 40:90] = 0.8  # a 50 x 40 square at (40, 30)
    integral = integral_image(edge_map(frames, "sobel"))
    on = torch.tensor([40.0, 30.0, 50.0, 40.0])
    moves = torch.tensor([[4.0, 0, 0, 0], [0, -4.0, 0, 0], [-6.0, -6.0, 12.0, 12.0], [6.0, 6.0, -12.0, -12.0]])
    boxes = torch.cat([on.view(1, 4), on + moves]).unsqueeze(0)
    for unit, band in (("pixels", 2.0), ("pixels", 1.0), ("fraction", 0.05)):
        scores = spatial_coherence(integral, boxes, band, unit)[0]
        assert (scores[0] > scores[1:]).all(), (unit, band, scores)
    canny = spatial_coherence(integral_image(edge_map(frames, "canny")), boxes)[0]
    assert (canny[0] > canny[1:]).all(), canny


def test_spatial_coherence_out_of_frame_handling():
    edges = torch.ones(1, 1, 20, 20, dtype=torch.float64)
    boxes = torch.tensor([[[5.0, 5.0, 10.0, 10.0], [-5.0, 5.0, 10.0, 10.0], [40.0, 40.0, 5.0, 5.0]]]).double()
    full = spatial_coherence(integral_image(edges), boxes, band=1.0)
    inside = spatial_coherence(integral_image(edges), boxes, band=1.0, inside_only=True)
    assert full[0, 0].item() == pytest.approx(1.0) and inside[0, 0].item() == pytest.approx(1.0)
    assert full[0, 1].item() < 0.6  # half the band is outside: it counts as no edge
    assert inside[0, 1].item() == pytest.approx(1.0)  # normalised by the visible band only
    assert full[0, 2].item() == 0.0 and inside[0, 2].item() == 0.0  # all outside: 0, not NaN


def test_spatial_coherence_gradcheck():
    edges = torch.rand(1, 1, 12, 14, dtype=torch.float64, requires_grad=True)
    # corners (of the boxes and of their bands) off the pixel grid, w != h (min(w, h) is a kink), one box
    # across the frame's edge
    boxes = torch.tensor([[[2.3, 1.7, 6.4, 5.2], [-1.4, 3.6, 5.3, 7.1], [8.2, 6.3, 4.1, 3.3]]], dtype=torch.float64)
    boxes.requires_grad_(True)
    for unit, band, inside in (("pixels", 1.15, False), ("fraction", 0.15, False), ("pixels", 1.15, True)):
        assert torch.autograd.gradcheck(
            lambda e, b: spatial_coherence(integral_image(e), b, band, unit, inside), (edges, boxes)
        ), (unit, inside)


# -- colour histograms -----------------------------------------------------------------------------------
def _count_reference(indices, box, num_bins):
    x, y, w, h = box
    height, width = indices.shape
    patch = indices[_pixel_mask(height, width, x, y, x + w, y + h)]
    if patch.numel() == 0:
        return torch.full((num_bins,), 1.0 / num_bins)
    return torch.bincount(patch, minlength=num_bins).float() / patch.numel()


def test_color_integral_histogram_uses_quantize_field_bins():
    frames = torch.rand(2, 3, 13, 17, generator=torch.Generator().manual_seed(2))
    frames[0, :, 0, :4] = torch.tensor([0.0, 0.25, 0.5, 1.0])  # bin edges
    integral = color_integral_histogram(frames, bins=4, stride=1)
    assert integral.shape == (2, 64, 14, 18) and integral.dtype == torch.float32
    assert integral.is_contiguous(memory_format=torch.channels_last)
    reference = integral_histogram(quantize_field(frames, 4), 64)
    assert torch.equal(integral, reference)


@pytest.mark.parametrize("stride", [1, 2])
def test_box_histograms_match_direct_counting(stride):
    frames = torch.rand(2, 3, 24, 30, generator=torch.Generator().manual_seed(3))
    indices = quantize_field(frames, 3)  # 27 joint bins
    integral = color_integral_histogram(frames, bins=3, stride=stride)
    boxes = [(0, 0, 30, 24), (2, 4, 10, 6), (-4, 6, 12, 8), (20, 16, 14, 12), (8, 8, 2, 2), (40, 2, 4, 4), (6, 6, 0, 4)]
    histograms = box_histograms(integral, torch.tensor([boxes, boxes[::-1]], dtype=torch.float32), stride=stride)
    assert histograms.shape == (2, len(boxes), 27)
    for b in range(2):
        for i, box in enumerate(boxes if b == 0 else boxes[::-1]):
            expected = _count_reference(indices[b], box, 27)
            assert torch.allclose(histograms[b, i], expected, atol=1e-6), (b, box)
    # the channel-first integral histogram of saltorch.saliency.features.histogram gives the same
    both = torch.tensor([boxes, boxes[::-1]], dtype=torch.float32)
    same = box_histograms(integral_histogram(indices, 27), both)
    assert torch.allclose(same, box_histograms(color_integral_histogram(frames, 3, 1), both))


def _few_colors(batch: int, height: int, width: int, seed: int) -> torch.Tensor:
    """Frames of a handful of colours, each jittered within its bins of 4 per channel: a few joint bins."""
    generator = torch.Generator().manual_seed(seed)
    palette = torch.tensor([[0.1, 0.1, 0.1], [0.9, 0.2, 0.1], [0.3, 0.6, 0.9], [0.6, 0.6, 0.4]])
    choice = torch.randint(0, len(palette), (batch, height, width), generator=generator)
    jitter = (torch.rand(batch, 3, height, width, generator=generator) - 0.5) * 0.04
    return (palette[choice].permute(0, 3, 1, 2) + jitter).clamp(0, 1)


@pytest.mark.parametrize("stride", [1, 2, 3])
def test_compact_color_integral_histogram_is_the_full_one_over_the_bins_present(stride):
    frames = _few_colors(2, 19, 23, seed=20)
    frames[1, :, :3, :3] = 1.0  # a colour only the second frame has: the bins are the batch's union
    full = color_integral_histogram(frames, bins=4, stride=stride)
    compact, present = compact_color_integral_histogram(frames, bins=4, stride=stride)
    expected = torch.unique(quantize_field(frames, 4))  # the bins some pixel falls in, by the definition
    assert torch.equal(present, expected) and 63 in present.tolist() and len(present) == 5
    assert torch.equal(compact, full[:, present])
    assert compact.is_contiguous(memory_format=torch.channels_last)
    absent = torch.ones(64, dtype=torch.bool)
    absent[present] = False
    assert not full[:, absent].any()


@pytest.mark.parametrize("bins, stride", [(4, 1), (4, 3), (2, 16), (9, 2)])
def test_opencvs_integral_and_torchs_running_sums_give_the_counts_by_the_definition(bins, stride, monkeypatch):
    # 9 bins: 729 joint bins, more channels than an OpenCV image holds (torch's sums); stride 16: 256 per cell
    frames = torch.rand(2, 3, 37, 41, generator=torch.Generator().manual_seed(24))
    indices = quantize_field(frames, bins)
    rows, cols = -(-37 // stride), -(-41 // stride)
    expected = torch.zeros(2, bins**3, rows + 1, cols + 1)
    for y in range(rows + 1):
        for x in range(cols + 1):  # the pixels above and left of grid point (y, x), counted
            block = indices[:, : y * stride, : x * stride].reshape(2, -1)
            for b in range(2):
                expected[b, :, y, x] = torch.bincount(block[b], minlength=bins**3).float()
    on_cpu = color_integral_histogram(frames, bins=bins, stride=stride)
    monkeypatch.setattr(likelihood_module, "_OPENCV_MAX_CHANNELS", 0)  # torch's running sums, as on a GPU
    by_torch = color_integral_histogram(frames, bins=bins, stride=stride)
    assert torch.equal(on_cpu, expected) and torch.equal(by_torch, expected)
    assert on_cpu.is_contiguous(memory_format=torch.channels_last)


def test_joint_color_bins_by_the_definition_and_a_region_cropped_from_the_frame():
    frames = _few_colors(1, 17, 22, seed=23)
    bins = joint_color_bins(frames, bins=4)
    per_channel = [[[min(int(frames[0, c, y, x] * 4), 3) for x in range(22)] for y in range(17)] for c in range(3)]
    expected = [[per_channel[0][y][x] * 16 + per_channel[1][y][x] * 4 + per_channel[2][y][x] for x in range(22)]
                for y in range(17)]
    assert bins.dtype == torch.long and bins[0].tolist() == expected
    region = (..., slice(3, 15), slice(4, 20))  # the frame's bins, cropped, are the region's
    assert torch.equal(joint_color_bins(frames[region].contiguous(), bins=4), bins[region])
    full, present = compact_color_integral_histogram(frames[region], bins=4, stride=2)
    given, given_present = compact_color_integral_histogram(frames[region], bins=4, stride=2, indices=bins[region])
    assert torch.equal(given, full) and torch.equal(given_present, present)
    with pytest.raises(ValueError, match="indices: expected"):
        compact_color_integral_histogram(frames, bins=4, stride=2, indices=bins[..., :5])
    spoiled = frames[region].clone()
    spoiled[0, 0, 2, 3] = float("nan")  # with its bins given the colours are not read; without, refused
    assert torch.equal(compact_color_integral_histogram(spoiled, bins=4, stride=2, indices=bins[region])[0], full)
    with pytest.raises(ValueError, match="contains NaN or inf"):
        compact_color_integral_histogram(spoiled, bins=4, stride=2)


@pytest.mark.parametrize("stride", [1, 2])
def test_box_histograms_of_a_compact_integral_equal_the_full_ones(stride):
    frames = _few_colors(1, 24, 30, seed=21)
    full = color_integral_histogram(frames, bins=4, stride=stride)
    compact, present = compact_color_integral_histogram(frames, bins=4, stride=stride)
    generator = torch.Generator().manual_seed(22)
    boxes = torch.cat([torch.rand(1, 40, 2, generator=generator) * 34 - 4,
                       torch.rand(1, 40, 2, generator=generator) * 16], dim=-1)
    boxes[0, 0] = torch.tensor([40.0, 2.0, 4.0, 4.0])  # outside: uniform
    boxes[0, 1] = torch.tensor([6.0, 6.0, 0.0, 4.0])  # no area: uniform
    boxes.requires_grad_(True)
    expected = box_histograms(full, boxes, stride=stride)
    got = box_histograms(compact, boxes, stride=stride, bins=present, num_bins=64)
    assert torch.equal(got, expected)  # the same numbers, not only close: the tracks cannot tell them apart
    weights = torch.rand(1, 40, 64, generator=generator)
    (grad_expected,) = torch.autograd.grad((expected * weights).sum(), boxes)
    (grad_got,) = torch.autograd.grad((got * weights).sum(), boxes)
    torch.testing.assert_close(grad_got, grad_expected)  # float32 sums, in another order
    with pytest.raises(ValueError, match="bins and num_bins"):
        box_histograms(compact, boxes, stride=stride, bins=present)
    with pytest.raises(ValueError, match="bins: expected"):
        box_histograms(compact, boxes, stride=stride, bins=present[:-1], num_bins=64)


def test_box_histograms_partial_pixels_and_sums():
    frames = torch.zeros(1, 3, 4, 8)
    frames[..., 4:] = 1.0  # columns 0-3 black (bin 0), 4-7 white (bin 7)
    integral = color_integral_histogram(frames, bins=2, stride=1)
    boxes = torch.tensor([[[3.5, 0.0, 1.0, 4.0], [2.0, 0.5, 3.0, 2.0], [1.0, 1.0, 1e-5, 1e-5]]])
    histograms = box_histograms(integral, boxes)
    assert histograms[0, 0, [0, 7]].tolist() == pytest.approx([0.5, 0.5])
    assert histograms[0, 1, [0, 7]].tolist() == pytest.approx([2 / 3, 1 / 3])
    assert torch.allclose(histograms.sum(-1), torch.ones(1, 3))
    assert torch.allclose(histograms[0, 2], torch.full((8,), 1 / 8))  # (nearly) empty: uniform


def test_box_histograms_gradcheck_in_the_box():
    frames = torch.rand(1, 3, 10, 12, generator=torch.Generator().manual_seed(4))
    integral = color_integral_histogram(frames, bins=2, stride=1).double()
    boxes = torch.tensor([[[1.3, 2.6, 5.2, 4.7], [4.4, 0.3, 6.1, 7.9]]], dtype=torch.float64, requires_grad=True)
    assert torch.autograd.gradcheck(lambda b: box_histograms(integral, b), (boxes,))


def _soft_share_reference(frames, bins):
    """Each pixel's share of every joint bin, by the definition: the product over channels of the hat
    function ``max(0, 1 - |p - k|)`` of bin k's centre, ``p`` the value in bin units from the first centre
    (clamped to the end centres). ``(B, H, W, bins ** C)``."""
    batch, channels, height, width = frames.shape
    position = (frames.double() * bins - 0.5).clamp(0, bins - 1)
    shares = torch.ones(batch, height, width, 1, dtype=torch.float64)
    for c in range(channels):
        hats = (1 - (position[:, c, ..., None] - torch.arange(bins, dtype=torch.float64)).abs()).clamp(min=0)
        shares = (shares[..., :, None] * hats[..., None, :]).flatten(-2)  # channel 0 most significant
    return shares


@pytest.mark.parametrize("stride", [1, 2])
def test_soft_histograms_match_the_linear_binning_definition(stride):
    frames = torch.rand(2, 3, 12, 14, generator=torch.Generator().manual_seed(10), dtype=torch.float64)
    frames[0, :, 0, :3] = torch.tensor([[0.0, 0.1, 1.0]] * 3)  # under the first and over the last centre
    shares = _soft_share_reference(frames, 3)
    integral = color_integral_histogram(frames, bins=3, stride=stride, soft=True)
    assert integral.shape == (2, 27, 12 // stride + 1, 14 // stride + 1) and integral.dtype == torch.float64
    assert integral.is_contiguous(memory_format=torch.channels_last)
    boxes = [(0, 0, 14, 12), (2, 4, 6, 6), (-4, 6, 12, 8), (8, 2, 4, 10)]  # on the block grid of both strides
    histograms = box_histograms(integral, torch.tensor([boxes, boxes], dtype=torch.float64), stride=stride)
    for b in range(2):
        for i, box in enumerate(boxes):
            mask = _pixel_mask(12, 14, box[0], box[1], box[0] + box[2], box[1] + box[3])
            expected = shares[b][mask].sum(0)
            assert torch.allclose(histograms[b, i], expected / expected.sum(), atol=1e-12), (b, box)


def test_soft_histograms_equal_hard_ones_on_bin_centers():
    # a colour on a bin centre counts wholly in its bin: the same integral as the hard bins
    generator = torch.Generator().manual_seed(11)
    frames = (torch.randint(0, 4, (2, 3, 9, 11), generator=generator).float() + 0.5) / 4
    hard = color_integral_histogram(frames, bins=4, stride=2)
    soft = color_integral_histogram(frames, bins=4, stride=2, soft=True)
    assert soft.dtype == torch.float32 and torch.equal(soft, hard)
    # off the centres the counts move to the neighbours but every pixel still counts once
    shifted = color_integral_histogram((frames + 0.05).clamp(max=1), bins=4, stride=2, soft=True)
    assert not torch.allclose(shifted, hard)
    assert torch.allclose(shifted[:, :, -1, -1].sum(1), torch.full((2,), 99.0))


@pytest.mark.parametrize("stride", [1, 2])
def test_soft_box_histograms_gradcheck_in_frames_and_boxes(stride):
    frames = torch.rand(1, 3, 5, 6, generator=torch.Generator().manual_seed(12), dtype=torch.float64)
    frames.requires_grad_(True)
    # every corner off the pixel (and block) grid, where the bilinear look-up is smooth
    boxes = torch.tensor([[[0.3, 0.6, 3.4, 2.9], [1.2, 1.4, 4.1, 3.3]]], dtype=torch.float64, requires_grad=True)

    def histograms(f, b):
        return box_histograms(color_integral_histogram(f, bins=2, stride=stride, soft=True), b, stride=stride)

    assert torch.autograd.gradcheck(histograms, (frames, boxes))


def test_temporal_coherence_gradcheck_through_soft_histograms():
    # eq. 14 end to end: boxes -> soft colour histograms of the frame -> chi2 against the previous box's
    frames = torch.rand(1, 3, 8, 9, generator=torch.Generator().manual_seed(13), dtype=torch.float64)
    frames.requires_grad_(True)
    previous_box = torch.tensor([[1.5, 1.5, 4.5, 4.5]], dtype=torch.float64)
    boxes = torch.tensor([[[1.7, 1.3, 4.6, 4.4], [2.6, 0.4, 5.3, 6.2]]], dtype=torch.float64, requires_grad=True)

    def cost(f, b):
        integral = color_integral_histogram(f, bins=2, stride=1, soft=True)
        previous = box_histograms(integral, previous_box.unsqueeze(1))[:, 0]
        return temporal_coherence(b, previous_box, box_histograms(integral, b), previous, 1.5, 2.0)

    assert torch.autograd.gradcheck(cost, (frames, boxes))


def test_box_scorer_soft_histograms_option():
    generator = torch.Generator().manual_seed(14)
    frames = torch.rand(1, 3, 24, 30, generator=generator)
    saliency = torch.rand(1, 1, 24, 30, generator=generator)
    previous_box = torch.tensor([[4.0, 5.0, 10.0, 9.0]])
    particles = (previous_box.unsqueeze(1) + torch.randn(1, 20, 4, generator=generator)).double()
    hard_first = BoxScorer(saliency, frames)
    assert not hard_first.config.soft_histograms  # the default stays the hard bins
    previous = hard_first.histograms(previous_box.unsqueeze(1))[:, 0].double()
    hard = BoxScorer(saliency, frames, previous_box=previous_box, previous_histogram=previous)
    full = color_integral_histogram(frames, 4, 2)
    assert torch.equal(hard.histogram_integral, full[:, hard.histogram_bins])  # the bins present, in order
    assert torch.equal(hard.histograms(particles), box_histograms(full, particles, stride=2))
    colors = frames.double().requires_grad_(True)
    soft = BoxScorer(saliency.double(), colors, likelihood(beta1=5.0, beta2=20.0, soft_histograms=True),
                     previous_box=previous_box, previous_histogram=previous)
    assert torch.allclose(soft.histogram_integral, color_integral_histogram(colors, 4, 2, soft=True))
    chi2 = chi_square_distance(box_histograms(soft.histogram_integral, particles, stride=2), previous.unsqueeze(1))
    moved = displacement(particles, previous_box.double())
    assert torch.allclose(soft.terms(particles)["temporal"], 5.0 * moved + 20.0 * chi2, atol=1e-9)
    soft(particles).sum().backward()  # the chi2 term now reaches the colours (the Sobel edges do too)
    assert torch.isfinite(colors.grad).all() and colors.grad.abs().sum() > 0
    colors.grad = None
    no_edges = BoxScorer(saliency.double(), colors, likelihood(b=0.0, soft_histograms=True),
                         previous_box=previous_box, previous_histogram=previous)
    no_edges(particles).sum().backward()  # only the colour histograms left between the score and the colours
    assert colors.grad.abs().sum() > 0


@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs CUDA")
def test_likelihood_terms_on_cuda_match_cpu():
    generator = torch.Generator().manual_seed(15)
    frames = torch.rand(2, 3, 40, 50, generator=generator)
    saliency = torch.rand(2, 1, 40, 50, generator=generator)
    boxes = torch.rand(2, 30, 4, generator=generator) * torch.tensor([35.0, 25.0, 15.0, 15.0]) + 1.0
    previous_box = boxes[:, 0]
    for soft in (False, True):
        results = []
        for device in ("cpu", "cuda"):
            first = BoxScorer(saliency.to(device), frames.to(device), likelihood(soft_histograms=soft))
            previous = first.histograms(previous_box.to(device).unsqueeze(1))[:, 0]
            scorer = BoxScorer(saliency.to(device), frames.to(device), likelihood(soft_histograms=soft),
                               previous_box=previous_box.to(device), previous_histogram=previous)
            results.append(scorer(boxes.to(device)))
        assert results[1].device.type == "cuda" and torch.allclose(results[1].cpu(), results[0], atol=1e-4)


# -- eq. 14 ----------------------------------------------------------------------------------------------
def test_chi2_term_by_hand():
    first = torch.tensor([[[0.5, 0.5, 0.0, 0.0], [0.25, 0.25, 0.5, 0.0]]])
    previous_histogram = torch.tensor([[0.25, 0.25, 0.5, 0.0]])
    previous_box = torch.tensor([[0.0, 0.0, 10.0, 10.0]])
    boxes = previous_box.expand(1, 2, 4)
    cost = temporal_coherence(boxes, previous_box, first, previous_histogram, beta1=3.0, beta2=2.0)
    # 1/2 (2 * 0.25^2 / 0.75 + 0.5^2 / 0.5) = 1/3; equal histograms: 0; no displacement
    assert cost[0].tolist() == pytest.approx([2.0 / 3.0, 0.0])


def test_temporal_coherence_by_hand():
    previous_box = torch.tensor([[10.0, 20.0, 40.0, 20.0], [0.0, 0.0, 10.0, 10.0]])
    boxes = torch.tensor(
        [[[14.0, 17.0, 40.0, 20.0], [10.0, 20.0, 48.0, 24.0]], [[0.0, 0.0, 10.0, 10.0], [-3.0, 4.0, 10.0, 10.0]]]
    )
    cost = temporal_coherence(boxes, previous_box, beta1=2.0, beta2=5.0)  # no histograms: the displacement only
    expected = [[2 * math.hypot(4 / 40, 3 / 20), 2 * math.hypot(8 / 40, 4 / 20)], [0.0, 2 * math.hypot(0.3, 0.4)]]
    assert torch.allclose(cost, torch.tensor(expected))
    pixels = displacement(boxes, previous_box, scale="pixels")
    assert torch.allclose(pixels, torch.tensor([[5.0, math.hypot(8, 4)], [0.0, 5.0]]))
    hist = torch.full((2, 2, 3), 1 / 3)
    other = torch.tensor([[1.0, 0.0, 0.0], [1 / 3, 1 / 3, 1 / 3]])
    with_color = temporal_coherence(boxes, previous_box, hist, other, beta1=2.0, beta2=5.0)
    chi2 = 0.5 * ((2 / 3) ** 2 / (4 / 3) + 2 * (1 / 3))
    assert torch.allclose(with_color, cost + torch.tensor([[5 * chi2, 5 * chi2], [0.0, 0.0]]))


def test_temporal_coherence_gradcheck():
    previous_box = torch.tensor([[3.0, 4.0, 10.0, 8.0]], dtype=torch.float64)
    boxes = torch.tensor([[[3.5, 4.2, 10.3, 7.6], [1.2, 6.1, 9.0, 8.8]]], dtype=torch.float64, requires_grad=True)
    histograms = torch.softmax(torch.rand(1, 2, 5, dtype=torch.float64), -1).requires_grad_(True)
    previous_histogram = torch.softmax(torch.rand(1, 5, dtype=torch.float64), -1)
    for scale in ("box", "pixels"):
        assert torch.autograd.gradcheck(
            lambda b, h: temporal_coherence(b, previous_box, h, previous_histogram, 1.5, 2.0, scale),
            (boxes, histograms),
        )
    # at zero displacement the norm's gradient is 0, not NaN
    still = previous_box.view(1, 1, 4).clone().requires_grad_(True)
    temporal_coherence(still, previous_box).sum().backward()
    assert torch.equal(still.grad, torch.zeros_like(still))


# -- eqs. 3, 16 ------------------------------------------------------------------------------------------
def test_particle_weight_forms_by_hand():
    f = torch.tensor([[0.5, 0.0, 1.0]])
    sc = torch.tensor([[0.2, 0.4, 0.0]])
    tc = torch.tensor([[1.0, 0.5, 0.0]])
    assert torch.allclose(log_weights_exponential(f, sc, tc, a=4.0, b=10.0), torch.tensor([[3.0, 3.5, 4.0]]))
    product = log_weights_product(f, sc, tc, eps=1e-6)
    expected = torch.tensor([[math.log(0.5 * 0.2) - 1.0, math.log(1e-6 * 0.4) - 0.5, math.log(1e-6)]])
    assert torch.allclose(product, expected)
    assert torch.isfinite(product).all()
    powered = log_weights_product(f, sc, tc, a=2.0, b=0.5)[0, 0]
    assert powered.item() == pytest.approx(2 * math.log(0.5) + 0.5 * math.log(0.2) - 1)
    assert PARTICLE_WEIGHTS["exponential"] is log_weights_exponential
    assert PARTICLE_WEIGHTS["product"] is log_weights_product
    # the product form on its own: proportional to F * Sc * exp(-Tc)
    log_w = log_weights_product(f[:, :1].expand(1, 2), torch.tensor([[0.2, 0.4]]), torch.zeros(1, 2))
    weights = torch.softmax(log_w, -1)
    assert torch.allclose(weights, torch.tensor([[1 / 3, 2 / 3]]))


# -- edge map --------------------------------------------------------------------------------------------
def test_edge_map_range_and_outputs():
    frames = torch.rand(2, 3, 20, 24, generator=torch.Generator().manual_seed(5))
    frames[1] = 0.5  # a flat frame: no edges
    for method in ("sobel", "canny"):
        edges = edge_map(frames, method)
        assert edges.shape == (2, 1, 20, 24) and edges.dtype == frames.dtype
        assert edges.min() >= 0 and edges.max() <= 1 and edges[0].max() == 1.0
        assert torch.equal(edges[1], torch.zeros_like(edges[1]))
    assert set(edge_map(frames, "canny").unique().tolist()) <= {0.0, 1.0}  # canny: the binary edges
    magnitude = edge_map(frames, "canny", canny_output="magnitude")
    assert magnitude[0].max() == 1.0 and len(magnitude[0].unique()) > 2
    with pytest.raises(ValueError, match="method"):
        edge_map(frames, "prewitt")
    with pytest.raises(ValueError, match="frames"):
        edge_map(torch.rand(1, 2, 5, 5))


def test_edge_map_sobel_is_differentiable():
    frames = torch.rand(1, 3, 8, 8, dtype=torch.float64, requires_grad=True)
    boxes = torch.tensor([[[1.5, 1.2, 4.3, 5.1]]], dtype=torch.float64)
    spatial_coherence(integral_image(edge_map(frames)), boxes).sum().backward()
    assert frames.grad is not None and torch.isfinite(frames.grad).all() and frames.grad.abs().sum() > 0


# -- degenerate boxes and the scorer ---------------------------------------------------------------------
DEGENERATE = [[0.0, 0.0, 0.0, 0.0], [5.0, 5.0, 0.0, 6.0], [-50.0, -50.0, 10.0, 10.0], [100.0, 3.0, 8.0, 8.0],
              [4.0, 4.0, -3.0, 5.0], [2.0, 2.0, 1e-9, 1e-9]]


def test_no_nan_for_degenerate_boxes():
    frames = torch.rand(1, 3, 16, 20, generator=torch.Generator().manual_seed(6))
    boxes = torch.tensor([DEGENERATE])
    edges = integral_image(edge_map(frames))
    for unit, band in (("pixels", 2.0), ("fraction", 0.1)):
        for inside in (False, True):
            assert torch.isfinite(spatial_coherence(edges, boxes, band, unit, inside)).all()
    histograms = box_histograms(color_integral_histogram(frames), boxes, stride=2)
    assert torch.isfinite(histograms).all() and torch.allclose(histograms.sum(-1), torch.ones(1, len(DEGENERATE)))
    previous_box = torch.tensor([[0.0, 0.0, 0.0, 0.0]])  # even a zero-size previous box (floored at 1 pixel)
    assert torch.isfinite(temporal_coherence(boxes, previous_box, histograms, histograms[:, 0], 1.0, 1.0)).all()
    previous = BoxScorer(frames[:, :1], frames).histograms(torch.tensor([[[3.0, 3.0, 8.0, 8.0]]]))[:, 0]
    for form in PARTICLE_WEIGHTS:
        scorer = BoxScorer(frames[:, :1], frames, likelihood(form=form),
                           previous_box=torch.tensor([[3.0, 3.0, 8.0, 8.0]]), previous_histogram=previous)
        assert torch.isfinite(scorer(boxes)).all(), form


def test_box_scorer_combines_the_terms():
    generator = torch.Generator().manual_seed(7)
    frames = torch.rand(2, 3, 30, 40, generator=generator)
    saliency = torch.rand(2, 1, 30, 40, generator=generator)
    previous_box = torch.tensor([[5.0, 6.0, 12.0, 10.0], [20.0, 10.0, 8.0, 14.0]])
    particles = previous_box.unsqueeze(1) + torch.randn(2, 50, 4, generator=generator)
    first = BoxScorer(saliency, frames)
    previous_histogram = first.histograms(previous_box.unsqueeze(1))[:, 0]
    assert previous_histogram.shape == (2, 64)
    settings = likelihood(a=3.0, b=4.0, beta1=1.5, beta2=2.5, band=1.5)
    scorer = BoxScorer(saliency, frames, settings, previous_box=previous_box, previous_histogram=previous_histogram)
    scores = scorer(particles)
    assert scores.shape == (2, 50) and scores.dtype == torch.float64
    f = object_description(integral_image(saliency**2), particles)
    sc = spatial_coherence(integral_image(edge_map(frames)), particles, 1.5)
    hist = box_histograms(color_integral_histogram(frames, 4, 2), particles, stride=2)
    tc = temporal_coherence(particles, previous_box, hist, previous_histogram, 1.5, 2.5)
    assert torch.allclose(scores, 3.0 * f + 4.0 * sc - tc.double(), atol=1e-5)
    # frame by frame, the same as a batch of one
    alone = BoxScorer(saliency[1:], frames[1:], settings, previous_box=previous_box[1:],
                      previous_histogram=previous_histogram[1:])
    assert torch.allclose(alone(particles[1:]), scores[1:], atol=1e-5)
    product = BoxScorer(saliency, frames, likelihood(form="product", band=1.5, beta1=1.5, beta2=2.5, a=1.0, b=1.0),
                        previous_box=previous_box, previous_histogram=previous_histogram)
    assert torch.allclose(product(particles), log_weights_product(f, sc, tc.double()), atol=1e-5)
    # the one score: tensor gains (the differentiable twin's) give what the numbers give
    tables = ScoreTables(scorer.object_integral, scorer.edge_integral, scorer.histogram_integral)
    gains = {"a": torch.tensor(3.0), "b": torch.tensor(4.0), "beta1": torch.tensor(1.5), "beta2": torch.tensor(2.5)}
    learned = particle_log_likelihood(tables, particles, settings, previous_box.double(), previous_histogram, gains)
    assert torch.allclose(learned, scores, atol=1e-9)


def test_box_scorer_leaves_out_terms_it_cannot_compute():
    frames = torch.rand(1, 3, 20, 20, generator=torch.Generator().manual_seed(8))
    saliency = torch.rand(1, 1, 20, 20, generator=torch.Generator().manual_seed(9))
    particles = torch.tensor([[[2.0, 3.0, 8.0, 9.0], [5.0, 5.0, 10.0, 6.0]]])
    only_f = BoxScorer(saliency, config=likelihood(a=2.0, b=0.0))  # no frames needed: no edges, no previous box
    assert torch.allclose(only_f(particles), 2.0 * object_description(integral_image(saliency**2), particles))
    assert only_f.edge_integral is None and only_f._histogram_integral is None
    terms = BoxScorer(saliency, frames, likelihood(beta2=0.0), previous_box=particles[:, 0]).terms(particles)
    assert terms["temporal"][0, 0] == 0.0 and terms["temporal"][0, 1] > 0
    with pytest.raises(ValueError, match="frames"):
        BoxScorer(saliency)  # b != 0 needs the edges
    with pytest.raises(ConfigError, match="likelihood.form: got 'sum', allowed: one of 'exponential', 'product'"):
        BoxScorer(saliency, frames, likelihood(form="sum"))
    with pytest.raises(ValueError, match="previous_histogram"):
        BoxScorer(saliency, frames, previous_box=particles[:, 0], previous_histogram=torch.full((1, 27), 1 / 27))
    with pytest.raises(ValueError, match="particles"):
        BoxScorer(saliency, frames)(torch.zeros(2, 3, 4))


def test_input_errors():
    integral = integral_image(torch.rand(1, 1, 6, 6))
    with pytest.raises(ValueError, match="edge_integral"):
        spatial_coherence(integral_image(torch.rand(1, 2, 6, 6)), torch.zeros(1, 2, 4))
    with pytest.raises(ValueError, match="boxes"):
        spatial_coherence(integral, torch.zeros(1, 2, 3))
    with pytest.raises(ValueError, match="band"):
        spatial_coherence(integral, torch.zeros(1, 2, 4), band=0.0)
    with pytest.raises(ValueError, match="band"):
        spatial_coherence(integral, torch.zeros(1, 2, 4), band=0.7, band_unit="fraction")
    with pytest.raises(ValueError, match="band_unit"):
        spatial_coherence(integral, torch.zeros(1, 2, 4), band_unit="percent")
    with pytest.raises(ValueError, match="previous_box"):
        temporal_coherence(torch.zeros(1, 2, 4), torch.zeros(1, 1, 4))
    with pytest.raises(ValueError, match="scale"):
        temporal_coherence(torch.zeros(1, 2, 4), torch.zeros(1, 4), scale="area")
    with pytest.raises(ValueError, match="previous_histogram"):
        temporal_coherence(torch.zeros(1, 2, 4), torch.zeros(1, 4), torch.zeros(1, 2, 8), torch.zeros(1, 7))
    with pytest.raises(ValueError, match="both"):
        temporal_coherence(torch.zeros(1, 2, 4), torch.zeros(1, 4), torch.zeros(1, 2, 8), None)
    with pytest.raises(ValueError, match="bins"):
        color_integral_histogram(torch.rand(1, 3, 4, 4), bins=17)
    with pytest.raises(ValueError, match="stride"):
        color_integral_histogram(torch.rand(1, 3, 4, 4), stride=0)
    with pytest.raises(ValueError, match="histogram_integral"):
        box_histograms(torch.zeros(1, 8, 5), torch.zeros(1, 2, 4))


def test_region_scorer_equals_the_whole_frame_scorer():
    generator = torch.Generator().manual_seed(0)
    frames = torch.rand(1, 3, 60, 80, generator=generator)
    saliency = torch.rand(1, 1, 60, 80, generator=generator)
    previous = torch.tensor([30.0, 20.0, 16.0, 12.0])
    history = torch.full((1, 64), 1 / 64)
    whole = BoxScorer(saliency, frames, previous_box=previous.view(1, 4), previous_histogram=history)
    region = RegionScorer(saliency, frames, previous_box=previous, previous_histogram=history)
    near = previous + torch.randn(1, 50, 4, generator=generator) * torch.tensor([3.0, 3.0, 1.0, 1.0])
    assert torch.allclose(region(near), whole(near), atol=1e-6)
    assert region._region[2] - region._region[0] < 80  # built on a part of the frame
    # boxes at the frame's edge and far from the first ones: the region grows to hold them
    far = torch.tensor([[[-4.0, 50.0, 10.0, 12.0], [70.0, -3.0, 12.0, 8.0]]])
    assert torch.allclose(region(far), whole(far), atol=1e-6)
    assert torch.allclose(region.histograms(near), whole.histograms(near), atol=1e-6)
    assert torch.allclose(region.object_scores(far), object_description(whole.object_integral, far), atol=1e-9)


def test_object_contrast_is_the_box_mean_minus_its_ring_mean_by_brute_force():
    # integer boxes whose ring (the box grown sqrt 2 times) is summed pixel by pixel with its partial pixels
    generator = torch.Generator().manual_seed(7)
    saliency = torch.rand(1, 1, 30, 40, generator=generator, dtype=torch.float64)
    boxes = torch.tensor([[[8.0, 6.0, 12.0, 10.0], [20.0, 10.0, 6.0, 8.0], [0.0, 0.0, 10.0, 10.0]]], dtype=torch.float64)
    squared = saliency[0, 0] ** 2
    fine = squared.repeat_interleave(8, 0).repeat_interleave(8, 1)  # 1/8-pixel grid: the ring's edges fall near it

    def mean(x, y, w, h):  # over the box's part inside the frame, by area on the fine grid, per box area
        x0, y0 = max(0, round(x * 8)), max(0, round(y * 8))
        x1, y1 = min(320, round((x + w) * 8)), min(240, round((y + h) * 8))
        return float(fine[y0:y1, x0:x1].sum()) / 64 / (w * h)

    got = object_contrast(integral_image(saliency ** 2), boxes)[0]
    for score, (x, y, w, h) in zip(got.tolist(), boxes[0].tolist()):
        gw, gh = w * (2 ** 0.5 - 1) / 2, h * (2 ** 0.5 - 1) / 2
        outer = mean(x - gw, y - gh, w + 2 * gw, h + 2 * gh) * 2  # per the box's area: over twice it
        assert score == pytest.approx(2 * mean(x, y, w, h) - outer, abs=0.02)
    # what it is for: a box shrunk onto an object's core no longer ties with the box that fits it
    blob = torch.zeros(1, 1, 40, 40, dtype=torch.float64); blob[..., 10:30, 10:30] = 1.0
    fits, core, large = object_contrast(integral_image(blob), torch.tensor([[[10.0, 10, 20, 20], [15, 15, 10, 10],
                                                                           [5, 5, 30, 30]]], dtype=torch.float64))[0]
    assert fits > core and fits > large


def test_the_contrast_object_score_is_the_particle_scores_object_term():
    saliency = torch.rand(1, 1, 80, 120, generator=torch.Generator().manual_seed(2)) * 0.3
    saliency[..., 20:60, 30:90] = 1.0
    frames = saliency.expand(1, 3, 80, 120).contiguous()
    # rings 12 px wider than the boxes each side: past the region's margin for eq. 13's band
    particles = torch.tensor([[[30.0, 20.0, 60.0, 40.0], [45.0, 30.0, 30.0, 20.0]]])
    config = LikelihoodConfig(object_score="contrast", spatial_gain=0.0)
    terms = BoxScorer(saliency, frames, config).terms(particles)
    expected = object_contrast(integral_image(saliency ** 2), particles)
    assert terms["object"][0].tolist() == pytest.approx(expected[0].tolist(), abs=1e-5)
    assert expected[0, 0] > expected[0, 1] + 0.5  # the box that fits, not its core
    region = RegionScorer(saliency, frames, config)  # its region must hold the rings too
    assert torch.allclose(region(particles), BoxScorer(saliency, frames, config)(particles), atol=1e-4)
