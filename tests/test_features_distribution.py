import math

import cv2
import numpy as np
import pytest
import torch

from saltorch.saliency.features.distribution import (
    ColorSpatialDistribution,
    GmmSpatialDistribution,
    color_spatial_distribution,
    fit_gmm,
    gmm_responsibilities,
    gmm_spatial_distribution,
    index_statistics,
    indexed_spatial_distribution,
    palette_index,
)

# --------------------------------------------------------------------------------------------------------------
# indexed image: spread and map by hand
# --------------------------------------------------------------------------------------------------------------


def three_color_index() -> torch.Tensor:
    """10 x 10: colour 1 a 3x3 square (rows/cols 2..4), colour 2 a 1x8 bar (row 8, cols 1..8), colour 0 the rest."""
    index = torch.zeros(1, 10, 10, dtype=torch.long)
    index[0, 2:5, 2:5] = 1
    index[0, 8, 1:9] = 2
    return index


def brute_force_statistics(index: np.ndarray, color: int) -> tuple[int, float, float]:
    """(pixel count, total |dx| + |dy| deviation, mean distance to centre) in normalised coordinates."""
    height, width = index.shape
    points = [
        ((j + 0.5) / width, (i + 0.5) / height) for i in range(height) for j in range(width) if index[i, j] == color
    ]
    mean_x = sum(p[0] for p in points) / len(points)
    mean_y = sum(p[1] for p in points) / len(points)
    deviation = sum(abs(x - mean_x) + abs(y - mean_y) for x, y in points)
    distance = sum(math.hypot(x - 0.5, y - 0.5) for x, y in points) / len(points)
    return len(points), deviation, distance


def test_square_spread_by_hand():
    # colour 1: x, y in {0.25, 0.35, 0.45}, mean 0.35: |dx| = 0.1, 0, 0.1 per row, 3 rows -> 0.6; same in y
    stats = index_statistics(three_color_index(), n_colors=4, spread="sum", dtype=torch.float64)
    assert stats.count[0].tolist() == [83.0, 9.0, 8.0, 0.0]
    assert stats.spread[0, 1].item() == pytest.approx(1.2 / 100)  # sum mode: divided by H W
    mean_stats = index_statistics(three_color_index(), n_colors=4, spread="mean", dtype=torch.float64)
    assert mean_stats.spread[0, 1].item() == pytest.approx(1.2 / 9)
    # colour 2, the bar: y constant; x in 0.15..0.85 step 0.1, |dx| = 0.35, 0.25, 0.15, 0.05 twice -> 1.6
    assert mean_stats.spread[0, 2].item() == pytest.approx(1.6 / 8)
    assert mean_stats.spread[0, 3].item() == 0.0  # absent colour


def test_spreads_and_distances_match_brute_force():
    index = three_color_index()
    for spread in ("sum", "mean"):
        stats = index_statistics(index, 3, spread=spread, dtype=torch.float64)
        for color in range(3):
            count, deviation, distance = brute_force_statistics(index[0].numpy(), color)
            expected = deviation / (count if spread == "mean" else 100)
            assert stats.spread[0, color].item() == pytest.approx(expected, abs=1e-12)
            assert stats.center_distance[0, color].item() == pytest.approx(distance, abs=1e-12)


@pytest.mark.parametrize("spread", ["sum", "mean"])
@pytest.mark.parametrize("score", ["inverse", "complement"])
@pytest.mark.parametrize("center_weighting", [False, True])
def test_indexed_map_by_hand(spread, score, center_weighting):
    index = three_color_index()
    stats = [brute_force_statistics(index[0].numpy(), color) for color in range(3)]
    spreads = np.array([d / (n if spread == "mean" else 100) for n, d, _ in stats])
    distances = np.array([dist for _, _, dist in stats])
    if score == "inverse":
        color_score = 1.0 / (spreads + 1e-3)
    else:
        color_score = 1.0 - (spreads - spreads.min()) / (spreads.max() - spreads.min())
    if center_weighting:
        color_score = color_score * (1.0 - (distances - distances.min()) / (distances.max() - distances.min()))
    expected = (color_score - color_score.min()) / (color_score.max() - color_score.min())
    saliency = indexed_spatial_distribution(
        index, 3, spread=spread, score=score, center_weighting=center_weighting, eps=1e-3, dtype=torch.float64
    )
    assert saliency.shape == (1, 1, 10, 10)
    for color in range(3):
        values = saliency[0, 0][index[0] == color]
        assert torch.allclose(values, torch.full_like(values, expected[color]), atol=1e-12)


def test_compact_color_beats_color_spread_over_the_image():
    # mean / complement (the default): the background spreads most -> 0; the compact square -> 1
    saliency = indexed_spatial_distribution(three_color_index(), 3)
    assert saliency[0, 0, 3, 3] == 1.0 and saliency[0, 0, 0, 0] == 0.0
    assert 0.0 < saliency[0, 0, 8, 4] < 1.0


def test_one_color_indexed_image_is_zero():
    saliency = indexed_spatial_distribution(torch.full((2, 6, 5), 7, dtype=torch.long), 8)
    assert torch.equal(saliency, torch.zeros(2, 1, 6, 5))


def test_palette_index_quantizes_each_channel():
    colors = torch.tensor([[0.0, 0.0, 0.0], [1.0, 1.0, 1.0], [0.13, 0.5, 0.99], [0.124, 0.126, 0.0]])
    index = palette_index(colors.T.reshape(1, 3, 1, 4), levels=8)
    # q = floor(8 x) clamped to 7: (1, 4, 7) -> 1 * 64 + 4 * 8 + 7; (0, 1, 0) -> 8
    assert index[0, 0].tolist() == [0, 511, 64 + 32 + 7, 8]


# --------------------------------------------------------------------------------------------------------------
# segmentation-based map on images
# --------------------------------------------------------------------------------------------------------------


def square_and_dots_image() -> torch.Tensor:
    """Grey background, a compact red square, and green 6x6 dots scattered over the whole image."""
    image = torch.full((1, 3, 64, 64), 0.5)
    image[:, :, 8:60:16, 8:60:16] = 0.0
    for top in range(2, 64, 16):
        for left in range(2, 64, 16):
            image[0, :, top : top + 6, left : left + 6] = torch.tensor([0.1, 0.9, 0.1]).view(3, 1, 1)
    image[0, :, 24:40, 24:40] = torch.tensor([0.9, 0.1, 0.1]).view(3, 1, 1)
    return image


def test_compact_square_is_salient_scattered_dots_are_not():
    image = square_and_dots_image()
    saliency = color_spatial_distribution(image, k=100, min_size=20)
    assert saliency.shape == (1, 1, 64, 64)
    assert saliency[0, 0, 32, 32] == 1.0  # the square
    assert saliency[0, 0, 4, 4] < 0.5  # a dot: its colour covers the image
    assert saliency[0, 0, 0, 12] < 0.5  # background


def test_working_side_keeps_the_map_size_and_the_answer():
    image = square_and_dots_image().repeat_interleave(2, dim=2).repeat_interleave(2, dim=3)  # 128 x 128
    full = color_spatial_distribution(image, k=100, min_size=80)
    shrunk = color_spatial_distribution(image, k=100, min_size=20, working_side=64)
    assert shrunk.shape == full.shape == (1, 1, 128, 128)
    assert shrunk[0, 0, 64, 64] > 0.9 and full[0, 0, 64, 64] == 1.0
    assert shrunk.min() == 0.0 and shrunk.max() == 1.0


@pytest.mark.parametrize("per_channel", [True, False])
def test_uniform_image_gives_zeros(per_channel):
    saliency = color_spatial_distribution(torch.full((2, 3, 30, 40), 0.7), per_channel=per_channel)
    assert torch.equal(saliency, torch.zeros(2, 1, 30, 40))


@pytest.mark.parametrize("size", [(1, 1), (2, 3), (5, 1)])
def test_tiny_images_have_a_defined_map(size):
    saliency = color_spatial_distribution(torch.rand(1, 3, *size), working_side=4)
    assert saliency.shape == (1, 1, *size) and torch.isfinite(saliency).all()
    assert saliency.min() >= 0 and saliency.max() <= 1


def test_color_batch_equals_single_frames_and_module():
    frames = torch.cat([square_and_dots_image(), square_and_dots_image().flip(-1), torch.rand(1, 3, 64, 64)])
    batched = color_spatial_distribution(frames, k=100, min_size=20, center_weighting=True)
    for i in range(3):
        single = color_spatial_distribution(frames[i : i + 1], k=100, min_size=20, center_weighting=True)
        assert torch.equal(batched[i : i + 1], single)
    module = ColorSpatialDistribution(k=100, min_size=20, center_weighting=True)
    assert torch.equal(module(frames), batched)


def test_real_image_object_beats_background(shared_data):
    stem = "0011"
    bgr = cv2.imread(str(shared_data / "saliency" / "ECSSD" / "images" / f"{stem}.jpg"))
    mask = cv2.imread(str(shared_data / "saliency" / "ECSSD" / "masks" / f"{stem}.png"), cv2.IMREAD_GRAYSCALE)
    image = torch.from_numpy(cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)).permute(2, 0, 1)[None].float() / 255.0
    saliency = color_spatial_distribution(image, working_side=128)[0, 0].numpy()
    inside = torch.from_numpy(mask > 127).numpy()
    assert saliency.shape == mask.shape
    assert saliency[inside].mean() > saliency[~inside].mean() + 0.1


@pytest.mark.parametrize(
    ("kwargs", "word"),
    [
        ({"image": torch.rand(1, 2, 8, 8)}, "image"),
        ({"image": torch.rand(8, 8)}, "image"),
        ({"image": torch.zeros(1, 3, 8, 8, dtype=torch.int64)}, "image"),
        ({"image": torch.tensor([[[[float("nan")]]]]).expand(1, 3, 4, 4)}, "image"),
        ({"image": torch.rand(1, 3, 8, 8), "palette_levels": 0}, "palette_levels"),
        ({"image": torch.rand(1, 3, 8, 8), "working_side": 0}, "working_side"),
        ({"image": torch.rand(1, 3, 8, 8), "spread": "median"}, "spread"),
        ({"image": torch.rand(1, 3, 8, 8), "score": "log"}, "score"),
    ],
)
def test_color_bad_arguments_raise_naming_them(kwargs, word):
    with pytest.raises(ValueError, match=word):
        color_spatial_distribution(**kwargs)


# --------------------------------------------------------------------------------------------------------------
# GMM spatial distribution
# --------------------------------------------------------------------------------------------------------------


def blob_on_background(batch: int = 1, size: int = 40) -> torch.Tensor:
    image = torch.full((batch, 3, size, size), 0.2)
    image[:, 0, 15:25, 12:22] = 0.9
    image[:, 2, 15:25, 12:22] = 0.6
    return image


@pytest.mark.parametrize("center_weighting", [False, True])
def test_gmm_blob_high_background_zero(center_weighting):
    saliency = gmm_spatial_distribution(blob_on_background(), center_weighting=center_weighting)
    assert saliency.shape == (1, 1, 40, 40)
    assert saliency[0, 0, 15:25, 12:22].min() > 0.99
    background = torch.ones(40, 40, dtype=torch.bool)
    background[15:25, 12:22] = False
    assert saliency[0, 0][background].max() < 0.01


def test_gmm_on_noisy_image_still_finds_blob():
    generator = torch.Generator().manual_seed(4)
    image = (blob_on_background(size=48) + 0.05 * torch.randn(1, 3, 48, 48, generator=generator)).clamp(0, 1)
    saliency = gmm_spatial_distribution(image, components=5)
    assert saliency[0, 0, 16:24, 13:21].mean() > 0.8 and saliency[0, 0, 35:, 35:].mean() < 0.1


def test_responsibilities_sum_to_one_and_recover_clusters():
    image = blob_on_background(batch=2)
    mixture = fit_gmm(image, components=3, working_side=None)
    resp = gmm_responsibilities(image, mixture)
    assert resp.shape == (2, 3, 40, 40)
    assert torch.allclose(resp.sum(dim=1), torch.ones(2, 40, 40), atol=1e-6)
    # the two colours are recovered as the means of the components that hold mass, in field units
    means = mixture.offset.transpose(1, 2) + mixture.scale * mixture.means  # (B, K, C)
    weights = mixture.log_weights.exp()
    held = weights[0] > 0.01
    found = sorted(tuple(round(v, 3) for v in mean.tolist()) for mean in means[0][held])
    assert found == [(0.2, 0.2, 0.2), (0.9, 0.2, 0.6)]
    assert sorted(weights[0][held].tolist()) == pytest.approx([100 / 1600, 1500 / 1600], abs=1e-4)


def test_responsibilities_sum_to_one_on_random_field():
    field = torch.randn(1, 2, 20, 30)
    resp = gmm_responsibilities(field, fit_gmm(field, components=4))
    assert torch.allclose(resp.sum(dim=1), torch.ones(1, 20, 30), atol=1e-5)
    assert (resp >= 0).all()


def test_gmm_gradcheck_float64():
    generator = torch.Generator().manual_seed(5)
    field = torch.rand(1, 3, 6, 6, generator=generator, dtype=torch.float64, requires_grad=True)

    def saliency(x):
        return gmm_spatial_distribution(x, components=2, iterations=3, working_side=None)

    assert torch.autograd.gradcheck(saliency, (field,), eps=1e-6, atol=1e-5)


def test_gmm_gradients_are_finite_on_degenerate_fields():
    for field in (blob_on_background(), torch.full((1, 3, 12, 12), 0.3)):
        field = field.clone().requires_grad_(True)
        gmm_spatial_distribution(field, working_side=16).square().sum().backward()
        assert torch.isfinite(field.grad).all()


def test_gmm_batch_equals_single_frames_and_module():
    # float64: in float32 the batched matmuls round differently and the min-max magnifies that to ~1e-4
    generator = torch.Generator().manual_seed(6)
    frames = torch.cat([blob_on_background(size=48), torch.rand(2, 3, 48, 48, generator=generator)]).double()
    batched = gmm_spatial_distribution(frames, working_side=24)
    for i in range(3):
        single = gmm_spatial_distribution(frames[i : i + 1], working_side=24)
        assert torch.allclose(batched[i : i + 1], single, atol=1e-9)
    assert torch.equal(GmmSpatialDistribution(working_side=24)(frames), batched)


def test_gmm_is_reproducible_and_generator_seeds_kmeans_plus_plus():
    field = torch.rand(1, 3, 32, 32)
    assert torch.equal(gmm_spatial_distribution(field), gmm_spatial_distribution(field))
    seeded_a = gmm_spatial_distribution(field, generator=torch.Generator().manual_seed(1))
    seeded_b = gmm_spatial_distribution(field, generator=torch.Generator().manual_seed(1))
    assert torch.equal(seeded_a, seeded_b) and seeded_a.min() >= 0 and seeded_a.max() <= 1


def test_gmm_motion_field_highlights_moving_patch():
    generator = torch.Generator().manual_seed(7)
    field = 0.05 * torch.randn(1, 2, 48, 64, generator=generator)  # flow noise, in pixels
    field[:, 0, 20:32, 40:52] += 3.0  # a patch moving right by 3 px
    field[:, 1, 20:32, 40:52] -= 1.0
    saliency = gmm_spatial_distribution(field)
    assert saliency[0, 0, 22:30, 42:50].mean() > 0.9 and saliency[0, 0, :, :30].mean() < 0.1


@pytest.mark.parametrize("full_resolution", [False, True])
def test_gmm_on_a_shrunk_copy_keeps_the_map_size_and_the_answer(full_resolution):
    image = blob_on_background(size=96)
    saliency = gmm_spatial_distribution(image, working_side=48, full_resolution=full_resolution)
    assert saliency.shape == (1, 1, 96, 96) and saliency[0, 0, 20, 17] > 0.9 and saliency[0, 0, 80, 80] < 0.05


@pytest.mark.parametrize("field", [torch.full((2, 3, 20, 20), 0.3), torch.full((1, 2, 7, 5), -2.0)])
def test_gmm_flat_field_gives_zeros(field):
    assert torch.equal(gmm_spatial_distribution(field), torch.zeros(field.shape[0], 1, *field.shape[-2:]))


@pytest.mark.parametrize("size", [(1, 1), (1, 4), (3, 2)])
def test_gmm_tiny_fields_have_a_defined_map(size):
    saliency = gmm_spatial_distribution(torch.rand(1, 3, *size), components=5)
    assert saliency.shape == (1, 1, *size) and torch.isfinite(saliency).all()
    assert saliency.min() >= 0 and saliency.max() <= 1


@pytest.mark.parametrize(
    ("kwargs", "word"),
    [
        ({"field": torch.rand(3, 8, 8)}, "field"),
        ({"field": torch.zeros(1, 3, 8, 8, dtype=torch.int32)}, "field"),
        ({"field": torch.tensor([1.0, float("nan")]).view(1, 1, 1, 2)}, "field"),
        ({"field": torch.rand(1, 3, 8, 8), "components": 0}, "components"),
        ({"field": torch.rand(1, 3, 8, 8), "iterations": 0}, "iterations"),
        ({"field": torch.rand(1, 3, 8, 8), "working_side": 0}, "working_side"),
    ],
)
def test_gmm_bad_arguments_raise_naming_them(kwargs, word):
    with pytest.raises(ValueError, match=word):
        gmm_spatial_distribution(**kwargs)
