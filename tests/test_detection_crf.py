"""The CRF of PAPER.md section 6: min-cut against brute force, contrast weights by hand, mean field."""

import itertools
import math

import numpy as np
import pytest
import torch

from saltorch.saliency.detection import (
    contrast_weights,
    crf_energy,
    crf_mean_field,
    crf_min_cut,
    crf_unary,
    detect_salient_object,
)

EIGHT_NEIGHBORS = [(dy, dx) for dy in (-1, 0, 1) for dx in (-1, 0, 1) if (dy, dx) != (0, 0)]


def plain_edges(image: torch.Tensor, pairwise_weight: float) -> list[tuple[int, int, float]]:
    """Every unordered 8-neighbour pair (i, j, weight) of one (3, H, W) image, written from the formula:
    gamma * exp(-beta ||I_p - I_p'||^2) / distance, beta = 1 / (2 * mean squared difference)."""
    _, height, width = image.shape
    pairs = []
    for y, x in itertools.product(range(height), range(width)):
        for dy, dx in EIGHT_NEIGHBORS:
            ny, nx = y + dy, x + dx
            if 0 <= ny < height and 0 <= nx < width and (y, x) < (ny, nx):
                squared = sum((image[c, y, x].item() - image[c, ny, nx].item()) ** 2 for c in range(3))
                pairs.append((y * width + x, ny * width + nx, squared, math.hypot(dy, dx)))
    mean = sum(p[2] for p in pairs) / len(pairs)
    beta = 1 / (2 * mean)
    return [(i, j, pairwise_weight * math.exp(-beta * squared) / distance) for i, j, squared, distance in pairs]


def plain_unaries(maps: torch.Tensor, weights) -> tuple[np.ndarray, np.ndarray]:
    """Flattened costs of a_p = 1 and a_p = 0 of one (K, H, W) stack: sum_k lambda_k F_k(a_p)."""
    flat = maps.flatten(1).double().numpy()
    lambdas = np.asarray(weights, dtype=float)[:, None]
    return (lambdas * (1 - flat)).sum(0), (lambdas * flat).sum(0)


def all_energies(maps, image, weights, pairwise_weight) -> tuple[np.ndarray, np.ndarray]:
    """(labelings (2^N, N), energies (2^N,)) of every labelling of one frame."""
    cost_salient, cost_background = plain_unaries(maps, weights)
    labelings = np.array(list(itertools.product([0, 1], repeat=cost_salient.size)), dtype=float)
    energies = labelings @ cost_salient + (1 - labelings) @ cost_background
    for i, j, weight in plain_edges(image, pairwise_weight):
        energies += weight * np.abs(labelings[:, i] - labelings[:, j])
    return labelings, energies


def random_case(generator, height, width, maps_count):
    maps = torch.rand(1, maps_count, height, width, generator=generator, dtype=torch.float64)
    image = torch.rand(1, 3, height, width, generator=generator, dtype=torch.float64)
    weights = torch.rand(maps_count, generator=generator, dtype=torch.float64)
    return maps, image, (weights / weights.sum()).tolist()


def test_min_cut_reaches_the_brute_force_minimum():
    generator = torch.Generator().manual_seed(0)
    changed_by_pairwise = 0
    for case, (height, width, maps_count, pairwise_weight) in enumerate(
        [(3, 3, 1, 0.3), (3, 3, 2, 1.0), (3, 4, 2, 0.5), (3, 4, 1, 1.0), (3, 4, 2, 2.0), (4, 3, 2, 0.2)] * 2
    ):
        maps, image, weights = random_case(generator, height, width, maps_count)
        labelings, energies = all_energies(maps[0], image[0], weights, pairwise_weight)
        mask = crf_min_cut(maps, image, weights, pairwise_weight)
        assert mask.shape == (1, 1, height, width) and mask.dtype == torch.bool
        flat = mask.flatten().double().numpy()
        row = int("".join(str(int(v)) for v in flat), 2)  # itertools.product order: the bits, first pixel first
        assert np.array_equal(labelings[row], flat)
        energy_of_mask = energies[row]
        assert energy_of_mask == pytest.approx(energies.min(), abs=1e-6), f"case {case}"
        # the module's own energy is the same formula
        assert crf_energy(mask, maps, image, weights, pairwise_weight).item() == pytest.approx(energy_of_mask)
        cost_salient, cost_background = plain_unaries(maps[0], weights)
        changed_by_pairwise += int(not np.array_equal(flat, (cost_salient < cost_background).astype(float)))
    assert changed_by_pairwise >= 3  # the pairwise term mattered in several cases, not only thresholding


def test_pairwise_removes_an_isolated_pixel_and_zero_weight_thresholds():
    maps = torch.full((1, 1, 3, 3), 0.2)
    maps[0, 0, 1, 1] = 0.7  # salient alone (margin 0.4) but its 8 edges cost 4 + 4 / sqrt(2) on a flat image
    image = torch.zeros(1, 3, 3, 3)
    assert not crf_min_cut(maps, image, (1.0,)).any()
    assert crf_min_cut(maps, image, (1.0,), pairwise_weight=0.0).sum() == 1


def test_frames_are_solved_independently():
    generator = torch.Generator().manual_seed(1)
    maps = torch.rand(3, 2, 6, 7, generator=generator)
    image = torch.rand(3, 3, 6, 7, generator=generator)
    image[1] *= 50  # beta is per frame: a frame's colour scale does not change its answer or the others'
    batched = crf_min_cut(maps, image, (0.5, 0.5))
    for b in range(3):
        assert torch.equal(batched[b : b + 1], crf_min_cut(maps[b : b + 1], image[b : b + 1], (0.5, 0.5)))


def test_contrast_weights_by_hand():
    image = torch.zeros(1, 3, 2, 2, dtype=torch.float64)
    image[0, 0, 0, 1] = 1.0  # top-right red 1
    image[0, 1, 1, 0] = 2.0  # bottom-left green 2
    # squared differences: right 1 (top), 4 (bottom); down 4 (left), 1 (right); down-right 0; down-left 5
    beta = 1 / (2 * (1 + 4 + 4 + 1 + 0 + 5) / 6)
    e = lambda squared: math.exp(-beta * squared)  # noqa: E731
    expected = torch.tensor(
        [
            [[e(1), 0], [e(4), 0]],  # right: edge from p to p + (0, 1)
            [[e(4), e(1)], [0, 0]],  # down
            [[e(0), 0], [0, 0]],  # down-right
            [[0, e(5)], [0, 0]],  # down-left: from (0, 1) to (1, 0)
        ],
        dtype=torch.float64,
    )[None]
    torch.testing.assert_close(contrast_weights(image), expected)


def test_contrast_weights_of_constant_and_tiny_images():
    weights = contrast_weights(torch.full((2, 3, 4, 5), 0.5))
    assert torch.isfinite(weights).all()
    assert (weights[:, 0, :, :4] == 1).all() and (weights[:, 0, :, 4] == 0).all()  # no right neighbour
    assert (weights[:, 3, :3, 1:] == 1).all() and (weights[:, 3, :, 0] == 0).all()  # down-left
    assert torch.equal(contrast_weights(torch.rand(1, 3, 1, 1)), torch.zeros(1, 4, 1, 1))


def test_unary_costs():
    maps = torch.tensor([[[[0.2]], [[1.0]]]])
    cost_salient, cost_background = crf_unary(maps, (0.25, 0.75))
    assert cost_salient.shape == (1, 1, 1, 1)
    assert cost_salient.item() == pytest.approx(0.25 * 0.8) and cost_background.item() == pytest.approx(0.8)


def test_mean_field_update_by_hand():
    """One update q_p = sigmoid((c0 - c1 + sum_p' w (2 q_p' - 1)) / T), neighbours summed by hand."""
    generator = torch.Generator().manual_seed(2)
    maps, image, weights = random_case(generator, 3, 4, 2)
    temperature = 0.7
    cost_salient, cost_background = plain_unaries(maps[0], weights)
    q0 = 1 / (1 + np.exp(-(cost_background - cost_salient) / temperature))
    message = np.zeros_like(q0)
    for i, j, weight in plain_edges(image[0], 1.3):
        message[i] += weight * (2 * q0[j] - 1)
        message[j] += weight * (2 * q0[i] - 1)
    q1 = 1 / (1 + np.exp(-(cost_background - cost_salient + message) / temperature))
    for iterations, expected in ((0, q0), (1, q1)):
        q = crf_mean_field(maps, image, weights, 1.3, iterations=iterations, temperature=temperature)
        np.testing.assert_allclose(q.flatten().numpy(), expected, rtol=1e-10)


def blob_scene(generator, height=40, width=50, noise=0.15):
    """Maps of a rectangle (rows 10:30, columns 15:40) in noise, on a noisy image of the same rectangle."""
    maps = torch.full((1, 3, height, width), 0.2)
    maps[..., 10:30, 15:40] = 0.8
    maps = (maps + noise * torch.randn(maps.shape, generator=generator)).clamp(0, 1)
    image = torch.full((1, 3, height, width), 0.3)
    image[:, :, 10:30, 15:40] = torch.tensor([0.9, 0.4, 0.2])[:, None, None]
    image = image + 0.05 * torch.randn(image.shape, generator=generator)
    return maps, image


def test_mean_field_agrees_with_min_cut_on_a_clear_blob():
    generator = torch.Generator().manual_seed(3)
    maps, image = blob_scene(generator, noise=0.3)  # noisy enough that thresholding leaves speckle
    exact = crf_min_cut(maps, image)
    q = crf_mean_field(maps, image)
    assert q.shape == (1, 1, 40, 50) and q.dtype == maps.dtype
    assert ((q >= 0) & (q <= 1)).all()
    approx = q > 0.5
    iou = (approx & exact).sum() / (approx | exact).sum()
    assert iou > 0.9
    thresholded = crf_min_cut(maps, image, pairwise_weight=0.0)
    assert (thresholded != exact).sum() > 20  # the smoothing did something


def test_mean_field_gradcheck():
    generator = torch.Generator().manual_seed(4)
    maps = (0.1 + 0.8 * torch.rand(1, 2, 5, 5, generator=generator, dtype=torch.float64)).requires_grad_()
    image = torch.rand(1, 3, 5, 5, generator=generator, dtype=torch.float64)
    assert torch.autograd.gradcheck(
        lambda m: crf_mean_field(m, image, (0.4, 0.6), iterations=3), (maps,), eps=1e-6, atol=1e-6
    )


@pytest.mark.parametrize("solver", ["min_cut", "mean_field"])
def test_detect_salient_object_box_of_a_blob(solver):
    generator = torch.Generator().manual_seed(5)
    maps, image = blob_scene(generator)
    maps, image = maps.repeat(2, 1, 1, 1), image.repeat(2, 1, 1, 1)
    maps[1], image[1] = 0.0, 0.5  # second frame: nothing salient, constant image
    mask, boxes = detect_salient_object(maps, image, solver=solver, box_fraction=1.0)
    assert mask.shape == (2, 1, 40, 50) and mask.dtype == torch.bool
    assert boxes[0].tolist() == [15.0, 10.0, 25.0, 20.0]
    assert not mask[1].any() and torch.isnan(boxes[1]).all()


@pytest.mark.parametrize("solver", ["min_cut", "mean_field"])
def test_one_pixel_images(solver):
    image = torch.rand(2, 3, 1, 1)
    maps = torch.tensor([0.9, 0.1]).view(2, 1, 1, 1).repeat(1, 3, 1, 1)
    # unit_peak would lift the faint frame's only pixel to full saliency: test the CRF itself
    mask, boxes = detect_salient_object(maps, image, solver=solver, unit_peak=False)
    assert mask.flatten().tolist() == [True, False]
    assert boxes[0].tolist() == [0.0, 0.0, 1.0, 1.0] and torch.isnan(boxes[1]).all()


def test_bad_input():
    maps, image = torch.rand(1, 3, 4, 5), torch.rand(1, 3, 4, 5)
    with pytest.raises(ValueError, match=r"maps: expected shape \(B, C, H, W\)"):
        crf_min_cut(maps[0], image)
    with pytest.raises(ValueError, match=r"maps: expected values in \[0, 1\]"):
        crf_min_cut(maps * 2, image)
    with pytest.raises(ValueError, match=r"maps: expected values in \[0, 1\]"):
        crf_mean_field(maps - 0.5, image)
    with pytest.raises(ValueError, match="maps: contains NaN"):
        detect_salient_object(torch.where(maps > 0.5, maps, torch.nan), image)
    with pytest.raises(ValueError, match=r"image: expected \(B, 3, H, W\)"):
        crf_min_cut(maps, image[:, :2])
    with pytest.raises(ValueError, match="to match maps"):
        crf_mean_field(maps, image[..., :4])
    with pytest.raises(ValueError, match="to match maps"):
        detect_salient_object(maps, image.repeat(2, 1, 1, 1))
    with pytest.raises(ValueError, match="image: contains NaN"):
        crf_min_cut(maps, image * torch.nan)
    with pytest.raises(ValueError, match="weights: expected one weight per map, K = 3, got 2"):
        crf_min_cut(maps, image, (0.5, 0.5))
    with pytest.raises(ValueError, match="weights: expected non-negative"):
        crf_unary(maps, (0.5, -0.5, 1.0))
    with pytest.raises(ValueError, match="weights: contains NaN"):
        crf_mean_field(maps, image, (0.5, math.nan, 0.5))
    with pytest.raises(ValueError, match="pairwise_weight"):
        crf_min_cut(maps, image, pairwise_weight=-1.0)
    with pytest.raises(ValueError, match="iterations"):
        crf_mean_field(maps, image, iterations=-1)
    with pytest.raises(ValueError, match="temperature"):
        crf_mean_field(maps, image, temperature=0.0)
    with pytest.raises(ValueError, match="solver"):
        detect_salient_object(maps, image, solver="graph_cut")
    with pytest.raises(ValueError, match="box_fraction"):
        detect_salient_object(maps, image, box_fraction=1.5)


def test_scale_to_unit_peak_by_hand():
    from saltorch.saliency.detection import scale_to_unit_peak

    maps = torch.zeros(1, 2, 2, 2)
    maps[0, 0, 0, 0], maps[0, 1, 0, 0] = 0.2, 0.3  # weighted sum 0.5 * 0.2 + 0.5 * 0.3 = 0.25 at the peak
    maps[0, 1, 1, 1] = 0.1
    scaled = scale_to_unit_peak(maps, [1.0, 1.0])
    assert torch.allclose(scaled[0, :, 0, 0], torch.tensor([0.8, 1.0]))  # 0.3 / 0.25 = 1.2 is clamped to 1
    assert torch.allclose(scaled[0, 1, 1, 1], torch.tensor(0.4))
    assert torch.equal(scale_to_unit_peak(torch.zeros(1, 2, 3, 3), [0.5, 0.5]), torch.zeros(1, 2, 3, 3))


def test_unit_peak_grows_a_faint_blob_into_the_mask():
    from saltorch.saliency.detection import detect_salient_object

    maps = torch.zeros(1, 3, 30, 30)
    maps[:, :, 10:20, 10:20] = 0.4  # weighted sum 0.4 < 1/2: the raw CRF sees nothing salient
    image = torch.full((1, 3, 30, 30), 0.5)
    image[:, 0, 10:20, 10:20] = 0.9
    assert torch.isnan(detect_salient_object(maps, image, unit_peak=False)[1]).all()
    assert detect_salient_object(maps, image)[1].tolist() == [[10.0, 10.0, 10.0, 10.0]]
