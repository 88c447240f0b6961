import math

import pytest
import torch

from saltorch.filter import (
    ESTIMATORS,
    RESAMPLERS,
    ParticleFilter,
    best_particle,
    clamp_boxes,
    effective_sample_size,
    random_walk,
    residual_resample,
    systematic_resample,
    weighted_mean,
)


def counts(indices: torch.Tensor, n: int) -> torch.Tensor:
    return torch.stack([torch.bincount(row, minlength=n) for row in indices])


@pytest.mark.parametrize("name", sorted(RESAMPLERS))
def test_resamplers_are_unbiased(name):
    # averaged over many draws, each particle is copied N * w_i times
    generator = torch.Generator().manual_seed(0)
    weights = torch.tensor([0.5, 0.25, 0.125, 0.0625, 0.0625], dtype=torch.float64)
    draws = RESAMPLERS[name](weights.expand(4000, -1).contiguous(), generator)
    assert draws.shape == (4000, 5) and draws.dtype == torch.long
    mean_counts = counts(draws, 5).double().mean(dim=0)
    assert torch.allclose(mean_counts, 5 * weights, atol=0.05)


@pytest.mark.parametrize("name", sorted(RESAMPLERS))
def test_one_heavy_particle_takes_all(name):
    weights = torch.zeros(3, 7, dtype=torch.float64)
    weights[:, 4] = 1.0
    assert (RESAMPLERS[name](weights, torch.Generator().manual_seed(1)) == 4).all()


@pytest.mark.parametrize("resampler", [systematic_resample, residual_resample])
def test_low_variance_schemes_copy_floor_or_ceil(resampler):
    # systematic and residual give every particle floor(N w) or more copies, and systematic at most ceil
    generator = torch.Generator().manual_seed(2)
    weights = torch.softmax(torch.randn(200, 10, generator=generator, dtype=torch.float64), dim=-1)
    copies = counts(resampler(weights, generator), 10).double()
    assert (copies >= (10 * weights).floor()).all()
    if resampler is systematic_resample:
        assert (copies <= (10 * weights).ceil()).all()
    assert (copies.sum(dim=-1) == 10).all()


def test_residual_with_integer_copies_is_deterministic():
    weights = torch.tensor([[0.5, 0.25, 0.25, 0.0]], dtype=torch.float64)
    assert residual_resample(weights, torch.Generator().manual_seed(3)).tolist() == [[0, 0, 1, 2]]


def test_effective_sample_size():
    assert effective_sample_size(torch.full((1, 50), 0.02)).item() == pytest.approx(50)
    assert effective_sample_size(torch.tensor([[1.0, 0, 0]])).item() == pytest.approx(1)
    assert effective_sample_size(torch.tensor([[0.5, 0.5, 0, 0]])).item() == pytest.approx(2)


def test_estimators():
    particles = torch.tensor([[[0.0, 0, 10, 10], [10, 20, 30, 40]]])
    weights = torch.tensor([[0.25, 0.75]])
    assert torch.allclose(weighted_mean(particles, weights), torch.tensor([[7.5, 15, 25, 32.5]]))
    assert torch.equal(best_particle(particles, weights), particles[:, 1])
    assert set(ESTIMATORS) == {"mean", "best"}


def test_random_walk_spread_scales_with_the_box():
    generator = torch.Generator().manual_seed(4)
    particles = torch.tensor([50.0, 60.0, 20.0, 40.0]).expand(1, 20000, 4).contiguous()
    moved = random_walk(particles, torch.tensor([0.1, 0.1, 0.05, 0.05]), (1000, 1000), 1.0, generator)
    spread = (moved - particles).std(dim=1)[0]
    assert torch.allclose(spread, torch.tensor([2.0, 4.0, 1.0, 2.0]), rtol=0.05)
    assert (moved - particles).mean(dim=1).abs().max() < 0.1


def test_clamp_keeps_centres_in_frame_and_minimum_size():
    boxes = torch.tensor([[[-50.0, 10, 20, 20], [90, 95, 20, 20], [10, 10, 0.5, 500]]])
    clamped = clamp_boxes(boxes, (100, 120), 4.0)[0]
    assert clamped[0].tolist() == [-10.0, 10.0, 20.0, 20.0]  # centre at x = 0
    assert clamped[1].tolist() == [90.0, 90.0, 20.0, 20.0]  # centre at y = 100
    assert clamped[2, 2].item() == 4.0 and clamped[2, 3].item() == 100.0


def test_filter_converges_on_a_score_peak():
    # a smooth score peaked at box (60, 40, 20, 20): the estimate walks there from (40, 30, 20, 20)
    target = torch.tensor([60.0, 40.0, 20.0, 20.0])

    def score(particles: torch.Tensor) -> torch.Tensor:
        return -((particles[..., :2] - target[:2]) ** 2).sum(dim=-1) / 8.0

    pf = ParticleFilter(torch.tensor([[40.0, 30.0, 20.0, 20.0]]), 200, torch.tensor([0.2, 0.2, 0.0, 0.0]),
                        (120, 160), generator=torch.Generator().manual_seed(5))
    for _ in range(30):
        estimate = pf.step(score)
    assert torch.allclose(estimate[0, :2], target[:2], atol=1.5)


def test_filter_batches_are_independent_and_seeded():
    boxes = torch.tensor([[10.0, 10, 8, 8], [40, 30, 12, 6]])

    def score(particles: torch.Tensor) -> torch.Tensor:
        return -particles[..., 0] / 10

    runs = []
    for _ in range(2):
        pf = ParticleFilter(boxes, 50, torch.tensor([0.1] * 4), (64, 64), generator=torch.Generator().manual_seed(6))
        runs.append(torch.stack([pf.step(score) for _ in range(5)]))
    assert torch.equal(runs[0], runs[1])
    single = ParticleFilter(boxes[1:], 50, torch.tensor([0.1] * 4), (64, 64), generator=torch.Generator().manual_seed(6))
    assert runs[0].shape == (5, 2, 4) and math.isfinite(single.step(score).sum().item())


def test_ess_fraction_controls_resampling():
    pf = ParticleFilter(torch.tensor([[10.0, 10, 8, 8]]), 10, torch.tensor([0.1] * 4), (64, 64), ess_fraction=0.5)
    pf.update(torch.zeros(1, 10))
    assert not pf.resample().item()  # uniform weights: ESS = N
    pf.update(torch.tensor([[10.0] + [0.0] * 9]))
    assert pf.resample().item()
    assert torch.allclose(pf.weights, torch.full((1, 10), 0.1))


def test_bad_input():
    with pytest.raises(ValueError, match=r"\(B, 4\)"):
        ParticleFilter(torch.zeros(4), 10, torch.zeros(4), (10, 10))
    with pytest.raises(ValueError, match="positive size"):
        ParticleFilter(torch.tensor([[0.0, 0, 0, 5]]), 10, torch.zeros(4), (10, 10))
    pf = ParticleFilter(torch.tensor([[1.0, 1, 5, 5]]), 10, torch.zeros(4), (10, 10))
    with pytest.raises(ValueError, match="NaN"):
        pf.update(torch.full((1, 10), float("nan")))
    with pytest.raises(ValueError, match="expected \\(1, 10\\)"):
        pf.update(torch.zeros(1, 9))
