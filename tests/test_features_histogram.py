import math

import numpy as np
import pytest
import torch

from saltorch.saliency.features.histogram import (
    CenterSurroundHistogram,
    center_surround_histogram,
    center_grid,
    chi_square_distance,
    integral_histogram,
    quantize_field,
    rectangle_shapes,
)
from saltorch.saliency.features.integral import box_sum

# ------------------------------------------------------------------------------------------------------------
# brute-force reference: loops over centres and rectangles, histograms by direct counting


def reference_half_extent(length: float) -> int:
    return max(0, math.floor((length - 1.0) / 2.0 + 0.5))


def reference_shapes(height, width, sizes, aspect_ratios):
    """The rounding rule of the docstring, written out again: odd sides, outer = sqrt(2) x, ring non-empty."""
    shapes = []
    for size in sizes:
        for aspect in aspect_ratios:
            length = size * min(height, width)
            rx = reference_half_extent(length * math.sqrt(aspect))
            ry = reference_half_extent(length / math.sqrt(aspect))
            orx = max(rx + 1, reference_half_extent(math.sqrt(2) * (2 * rx + 1)))
            ory = max(ry + 1, reference_half_extent(math.sqrt(2) * (2 * ry + 1)))
            shapes.append((rx, ry, orx, ory))
    return shapes


def reference_bins(image: np.ndarray, bins: int, low: np.ndarray, high: np.ndarray, mode: str) -> np.ndarray:
    """(C, H, W) -> (H, W) joint index or (C, H, W) per-channel index, pixel by pixel."""
    channels, height, width = image.shape
    per_channel = np.zeros((channels, height, width), dtype=np.int64)
    for c in range(channels):
        for y in range(height):
            for x in range(width):
                value = min(max(image[c, y, x], low[c]), high[c])
                per_channel[c, y, x] = min(int(math.floor((value - low[c]) / (high[c] - low[c]) * bins)), bins - 1)
    if mode == "per_channel":
        return per_channel
    joint = np.zeros((height, width), dtype=np.int64)
    for c in range(channels):
        joint = joint * bins + per_channel[c]
    return joint


def reference_histogram(labels: np.ndarray, bins: int, mode: str, rows: slice, cols: slice, ring_of=None):
    """Normalised histogram of a rectangle (or of the ring between ``ring_of`` and it), by counting."""
    mask = np.zeros(labels.shape[-2:], dtype=bool)
    mask[rows, cols] = True
    if ring_of is not None:
        inner = np.zeros_like(mask)
        inner[ring_of[0], ring_of[1]] = True
        mask &= ~inner
    if mode == "joint":
        counts = np.bincount(labels[mask], minlength=bins).astype(np.float64)
        return counts / counts.sum()
    marginals = []
    for channel_labels in labels:
        counts = np.bincount(channel_labels[mask], minlength=bins).astype(np.float64)
        marginals.append(counts / counts.sum())
    return np.concatenate(marginals)


def reference_chi2(first: np.ndarray, second: np.ndarray) -> float:
    total = 0.0
    for a, b in zip(first, second):
        if a + b > 0:
            total += (a - b) ** 2 / (a + b)
    return 0.5 * total


def reference_center_surround(image, bins, value_range, mode, sizes, aspect_ratios, stride):
    """(C, H, W) numpy -> (H, W) un-normalised map at the image's own size."""
    channels, height, width = image.shape
    table = np.broadcast_to(np.asarray(value_range, dtype=np.float64), (channels, 2))
    labels = reference_bins(image, bins, table[:, 0], table[:, 1], mode)
    num_bins = bins**channels if mode == "joint" else bins
    shapes = reference_shapes(height, width, sizes, aspect_ratios)
    start_x, start_y = ((width - 1) % stride) // 2, ((height - 1) % stride) // 2
    ys, xs = np.mgrid[0:height, 0:width]
    saliency = np.zeros((height, width))
    for cy in range(start_y, height, stride):
        for cx in range(start_x, width, stride):
            best, best_shape = -1.0, None
            for rx, ry, orx, ory in shapes:
                if cx - orx < 0 or cx + orx > width - 1 or cy - ory < 0 or cy + ory > height - 1:
                    continue  # [Liu07]: only rectangles (with their surround) inside the image
                inner = (slice(cy - ry, cy + ry + 1), slice(cx - rx, cx + rx + 1))
                outer = (slice(cy - ory, cy + ory + 1), slice(cx - orx, cx + orx + 1))
                center_hist = reference_histogram(labels, num_bins, mode, *inner)
                ring_hist = reference_histogram(labels, num_bins, mode, *outer, ring_of=inner)
                chi2 = reference_chi2(center_hist, ring_hist)
                if chi2 > best:  # strict: the first of equal maxima wins
                    best, best_shape = chi2, (rx, ry)
            if best_shape is None:
                continue
            rx, ry = best_shape
            variance = (2 * rx + 1) * (2 * ry + 1) / 3.0
            inside = (np.abs(xs - cx) <= rx) & (np.abs(ys - cy) <= ry)
            weight = np.exp(-0.5 * ((xs - cx) ** 2 + (ys - cy) ** 2) / variance)
            saliency += np.where(inside, weight * best, 0.0)
    return saliency


def blocky_image(channels: int, height: int, width: int, seed: int) -> torch.Tensor:
    """Random 4x4 blocks plus a little noise: structure at several scales, so chi2 varies and has no ties."""
    generator = torch.Generator().manual_seed(seed)
    blocks = torch.rand(1, channels, height // 4, width // 4, generator=generator, dtype=torch.float64)
    image = torch.nn.functional.interpolate(blocks, size=(height, width), mode="nearest")
    return (image + 0.15 * torch.rand(1, channels, height, width, generator=generator, dtype=torch.float64)).clamp(0, 1)


@pytest.mark.parametrize(
    "mode, bins, channels, value_range",
    [("joint", 3, 3, (0.0, 1.0)), ("per_channel", 4, 3, (0.0, 1.0)), ("joint", 4, 2, ((0.0, 1.0), (0.2, 0.9)))],
)
def test_matches_brute_force(mode, bins, channels, value_range):
    image = blocky_image(channels, 24, 32, seed=bins + channels)
    options = dict(sizes=(0.2, 0.35, 0.5), aspect_ratios=(0.5, 1.0, 2.0), stride=3)
    expected = reference_center_surround(image[0].numpy(), bins, value_range, mode, **options)
    assert expected.max() > 0
    raw = center_surround_histogram(
        image, value_range=value_range, bins=bins, mode=mode, working_side=32, normalize=False, **options
    )
    assert raw.shape == (1, 1, 24, 32)
    assert np.allclose(raw[0, 0].numpy(), expected, atol=1e-5)
    normalized = center_surround_histogram(
        image, value_range=value_range, bins=bins, mode=mode, working_side=None, **options
    )
    scaled = (expected - expected.min()) / (expected.max() - expected.min())
    assert np.allclose(normalized[0, 0].numpy(), scaled, atol=1e-5)


def test_float32_matches_float64():
    image = blocky_image(3, 24, 32, seed=7)
    options = dict(bins=3, sizes=(0.2, 0.35, 0.5), stride=2, working_side=None)
    single = center_surround_histogram(image.float(), **options)
    double = center_surround_histogram(image, **options)
    assert single.dtype == torch.float32 and double.dtype == torch.float64
    assert torch.allclose(single.double(), double, atol=1e-4)


# ------------------------------------------------------------------------------------------------------------
# the parts


def test_quantize_joint_and_per_channel_by_hand():
    # two channels, 3 bins over (0, 1): edges at 1/3 and 2/3; -0.5 clamps to bin 0, 7 to bin 2
    field = torch.tensor([[0.0, 0.5, 1.0, -0.5], [0.9, 0.1, 0.4, 7.0]]).view(1, 2, 1, 4)
    per_channel = quantize_field(field, 3, (0.0, 1.0), mode="per_channel")
    assert per_channel.dtype == torch.long and per_channel.shape == (1, 2, 1, 4)
    assert per_channel[0, :, 0].tolist() == [[0, 1, 2, 0], [2, 0, 1, 2]]
    joint = quantize_field(field, 3, (0.0, 1.0))
    assert joint.shape == (1, 1, 4) and joint[0, 0].tolist() == [0 * 3 + 2, 1 * 3 + 0, 2 * 3 + 1, 0 * 3 + 2]
    # per-channel ranges: a motion field, x in (-8, 8), y in (-2, 2), 2 bins each
    motion = torch.tensor([[3.0, -3.0], [-1.0, 1.5]]).view(1, 2, 1, 2)
    assert quantize_field(motion, 2, ((-8, 8), (-2, 2)))[0, 0].tolist() == [1 * 2 + 0, 0 * 2 + 1]


def test_integral_histogram_box_counts_match_direct_counting():
    generator = torch.Generator().manual_seed(0)
    indices = torch.randint(0, 5, (2, 9, 11), generator=generator)
    integral = integral_histogram(indices, 5)
    assert integral.shape == (2, 5, 10, 12) and integral.dtype == torch.float32
    assert torch.equal(integral[:, :, 0], torch.zeros(2, 5, 12))
    assert torch.equal(integral[..., 0], torch.zeros(2, 5, 10))
    boxes = [(0, 0, 11, 9), (2, 3, 4, 5), (7, 1, 1, 1), (10, 8, 1, 1), (1, 6, 9, 2)]  # x, y, w, h
    from_box_sum = box_sum(integral.double(), torch.tensor([boxes] * 2, dtype=torch.float64))  # (B, N, K)
    for frame in range(2):
        for number, (x, y, w, h) in enumerate(boxes):
            direct = torch.bincount(indices[frame, y : y + h, x : x + w].reshape(-1), minlength=5).float()
            corners = integral[frame, :, y + h, x + w] - integral[frame, :, y, x + w]
            corners = corners - integral[frame, :, y + h, x] + integral[frame, :, y, x]
            assert torch.equal(corners, direct)
            assert torch.equal(from_box_sum[frame, number].float(), direct)


def test_integral_histogram_per_channel_concatenates_marginals():
    indices = torch.tensor([[[[0, 1], [1, 1]], [[2, 2], [0, 2]]]])  # (1, 2, 2, 2), 3 bins per channel
    whole_image = integral_histogram(indices, 3)[0, :, 2, 2]
    assert whole_image.tolist() == [1.0, 3.0, 0.0, 1.0, 0.0, 3.0]


def test_chi_square_by_hand():
    first = torch.tensor([0.5, 0.5, 0.0, 0.0])
    second = torch.tensor([0.25, 0.25, 0.5, 0.0])  # last bin empty in both: 0 / 0 counts 0
    # 1/2 [ (0.25^2 / 0.75) * 2 + 0.5^2 / 0.5 ] = 1/2 [ 1/6 + 1/2 ] = 1/3
    assert chi_square_distance(first, second).item() == pytest.approx(1.0 / 3.0, abs=1e-7)
    assert chi_square_distance(first, first).item() == 0.0
    assert chi_square_distance(torch.tensor([1.0, 0.0]), torch.tensor([0.0, 1.0])).item() == 1.0


def test_rectangle_shapes_and_grid_follow_the_rule():
    shapes = rectangle_shapes(48, 64, (0.1, 0.5), (1.0, 2.0))
    assert shapes == [tuple(s) for s in reference_shapes(48, 64, (0.1, 0.5), (1.0, 2.0))]
    # 0.5 * 48 = 24 px square -> 25 px (rx 12); outer 25 sqrt(2) = 35.4 -> 35 px (rx 17)
    assert shapes[2] == (12, 12, 17, 17)
    assert center_grid(10, 3).tolist() == [0, 3, 6, 9] and center_grid(12, 3).tolist() == [1, 4, 7, 10]


# ------------------------------------------------------------------------------------------------------------
# invariances


def test_output_in_unit_range_and_batch_equals_single_calls():
    generator = torch.Generator().manual_seed(3)
    frames = torch.rand(4, 3, 60, 80, generator=generator)
    frames[1, :, 20:40, 30:50] = torch.tensor([0.9, 0.1, 0.1]).view(3, 1, 1)
    batched = center_surround_histogram(frames)
    assert batched.shape == (4, 1, 60, 80) and torch.isfinite(batched).all()
    assert batched.min() >= 0 and batched.max() <= 1
    assert torch.allclose(batched.amax(dim=(1, 2, 3)), torch.ones(4))
    singles = torch.cat([center_surround_histogram(frame[None]) for frame in frames])
    assert torch.allclose(batched, singles, atol=1e-5)


def test_uniform_image_gives_zero_map():
    for value in (0.0, 0.37, 1.0):
        saliency = center_surround_histogram(torch.full((2, 3, 48, 64), value))
        assert torch.equal(saliency, torch.zeros(2, 1, 48, 64))


def test_compact_blob_is_most_salient():
    generator = torch.Generator().manual_seed(5)
    image = 0.45 + 0.1 * torch.rand(1, 3, 120, 160, generator=generator)  # mildly textured grey
    inside = torch.zeros(120, 160, dtype=torch.bool)
    inside[40:80, 90:130] = True
    image[:, :, inside] = torch.tensor([0.85, 0.2, 0.15]).view(1, 3, 1)
    saliency = center_surround_histogram(image)[0, 0]
    assert saliency[inside].mean() > 3 * saliency[~inside].mean()
    peak = torch.nonzero(saliency == saliency.max())[0]
    assert inside[peak[0], peak[1]]


def test_motion_patch_is_highlighted():
    motion = torch.zeros(2, 2, 96, 128)
    inside = torch.zeros(96, 128, dtype=torch.bool)
    inside[30:60, 20:55] = True
    motion[0, 0, inside] = 3.0  # displacement (3, 0) px
    motion[1, :, inside] = torch.tensor([-2.0, 2.5]).view(2, 1)
    module = CenterSurroundHistogram(value_range=(-8.0, 8.0), bins=8)
    saliency = module(motion)[:, 0]
    assert saliency.shape == (2, 96, 128)
    for frame in saliency:
        assert frame[inside].mean() > 3 * frame[~inside].mean()
    # per-channel histograms: 8 bins of 2 px over (-8, 8), so 0 and 3 fall in different x bins
    marginal = center_surround_histogram(motion, value_range=(-8.0, 8.0), bins=8, mode="per_channel")[0, 0]
    assert marginal[inside].mean() > 3 * marginal[~inside].mean()


def test_module_matches_function():
    image = torch.rand(1, 3, 40, 50)
    module = CenterSurroundHistogram(bins=4, stride=3, working_side=40)
    assert torch.equal(module(image), center_surround_histogram(image, bins=4, stride=3, working_side=40))


# ------------------------------------------------------------------------------------------------------------
# bad input and tiny images


@pytest.mark.parametrize(
    "field, options, message",
    [
        (torch.rand(3, 32, 32), {}, "shape"),
        (torch.randint(0, 255, (1, 3, 32, 32)), {}, "floating"),
        (torch.full((1, 3, 8, 8), float("nan")), {}, "NaN"),
        ("not a tensor", {}, "tensor"),
        (torch.rand(1, 3, 32, 32), {"bins": 1}, "bins"),
        (torch.rand(1, 3, 32, 32), {"bins": 2.5}, "bins"),
        (torch.rand(1, 3, 32, 32), {"value_range": (1.0, 0.0)}, "low < high"),
        (torch.rand(1, 3, 32, 32), {"value_range": ((0, 1), (0, 1))}, "value_range"),
        (torch.rand(1, 3, 32, 32), {"value_range": (0.0, 1.0, 2.0)}, "value_range"),
        (torch.rand(1, 3, 32, 32), {"bins": 32}, "per_channel"),
        (torch.rand(1, 3, 32, 32), {"mode": "marginal"}, "mode"),
        (torch.rand(1, 3, 32, 32), {"stride": 0}, "stride"),
        (torch.rand(1, 3, 32, 32), {"working_side": 0}, "working_side"),
        (torch.rand(1, 3, 32, 32), {"sizes": (0.2, -0.1)}, "sizes"),
        (torch.rand(1, 3, 32, 32), {"aspect_ratios": ()}, "aspect_ratios"),
    ],
)
def test_bad_input_raises_clear_value_error(field, options, message):
    with pytest.raises(ValueError, match=message):
        center_surround_histogram(field, **options)


def test_bad_indices_raise():
    with pytest.raises(ValueError, match="long"):
        integral_histogram(torch.zeros(1, 4, 4), 3)
    with pytest.raises(ValueError, match=r"\[0, 3\)"):
        integral_histogram(torch.full((1, 4, 4), 3), 3)


@pytest.mark.parametrize("size", [(1, 1), (4, 4), (2, 7), (5, 3)])
def test_tiny_images_give_defined_results(size):
    image = torch.rand(2, 3, *size)
    saliency = center_surround_histogram(image)
    assert saliency.shape == (2, 1, *size)
    assert torch.isfinite(saliency).all() and saliency.min() >= 0 and saliency.max() <= 1
    raw = center_surround_histogram(image, normalize=False)
    assert torch.isfinite(raw).all() and raw.min() >= 0
    if min(size) < 3:  # no 1-px rectangle with its 3-px surround fits: nothing to measure
        assert torch.equal(saliency, torch.zeros_like(saliency))


def test_half_precision_field_keeps_its_dtype():
    image = torch.rand(1, 3, 30, 40).to(torch.bfloat16)
    saliency = center_surround_histogram(image)
    assert saliency.dtype == torch.bfloat16 and torch.isfinite(saliency.float()).all()


@pytest.mark.parametrize("bins", [2, 4, 16])
@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
def test_quantize_field_on_the_unit_range_matches_the_formula_in_float64_at_the_bin_edges(bins, dtype):
    # the unit range with a power of two of bins is scaled in the field's own dtype: the bins must be those of
    # floor(v * bins) in float64, on every bin edge and just below it
    edges = torch.arange(bins + 1, dtype=torch.float64) / bins
    values = torch.cat([edges, (edges - 1e-7).clamp(0, 1), torch.rand(200, dtype=torch.float64)]).to(dtype)
    field = values[torch.randperm(len(values))[: 3 * 60]].view(1, 3, 6, 10)
    expected = (field.double() * bins).floor().long().clamp(0, bins - 1)
    assert torch.equal(quantize_field(field, bins, mode="per_channel"), expected)
    joint = expected[:, 0] * bins * bins + expected[:, 1] * bins + expected[:, 2]
    assert torch.equal(quantize_field(field, bins), joint)
