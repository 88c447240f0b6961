import math

import pytest
import torch

from saltorch.config import TrackerConfig
from saltorch.errors import ConfigError
from saltorch.tracking.filter import (
    ESTIMATORS,
    MOTION_MODELS,
    RESAMPLERS,
    WALK_DRAWS,
    WALK_SCALES,
    GaussianDraws,
    ParticleFilter,
    SobolDraws,
    best_particle,
    clamp_boxes,
    differentiable_step,
    effective_sample_size,
    mean_side,
    random_walk,
    residual_resample,
    soft_resample,
    systematic_resample,
    weighted_mean,
)


def settings(particles: int, noise: list[float], **keys) -> TrackerConfig:
    """The tracker section with N particles and that random-walk noise."""
    return TrackerConfig(particles=particles, motion_noise=list(noise), **keys)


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


def test_walk_on_the_mean_side_moves_a_thin_box_as_far_across_as_along():
    box = torch.tensor([[[50.0, 60.0, 4.0, 16.0]]])
    assert mean_side(box).tolist() == [[[10.0, 10.0, 4.0, 16.0]]]  # (4 + 16) / 2 in x and y, own sides for w, h
    assert WALK_SCALES["sides"](box).tolist() == [[[4.0, 16.0, 4.0, 16.0]]]
    draws = torch.tensor([[[1.0, -2.0, 0.5, 1.0]]])
    moved = random_walk(box, torch.tensor([0.25, 0.25, 0.1, 0.1]), (200, 200), 1.0, draws=draws, scale_of=mean_side)
    assert moved[0, 0].tolist() == pytest.approx([52.5, 55.0, 4.2, 17.6])  # 1 * 0.25 * 10, -2 * 0.25 * 10, ...
    # the filter's walk, from the config: x and y spread alike about a thin box, by the mean side
    config = settings(20000, [0.25, 0.25, 0.0, 0.0], walk_scale="mean_side")
    pf = ParticleFilter(box[0], (1000, 1000), config, generator=torch.Generator().manual_seed(3))
    spread = (pf.particles - box).std(dim=1)[0]
    assert torch.allclose(spread[:2], torch.tensor([2.5, 2.5]), rtol=0.05) and spread[2:].abs().max() == 0
    sides = ParticleFilter(box[0], (1000, 1000), settings(20000, [0.25, 0.25, 0.0, 0.0]),
                           generator=torch.Generator().manual_seed(3))
    assert torch.allclose((sides.particles - box).std(dim=1)[0, :2], torch.tensor([1.0, 4.0]), rtol=0.05)
    from saltorch.config import load_config
    from saltorch.tracking.learning import LearnableTracker

    with pytest.raises(ConfigError, match="tracker.walk_scale"):
        load_config(None, ["tracker.walk_scale=diagonal"])
    with pytest.raises(ValueError, match="tracker.walk_scale: the walk on the mean side is not in the twin"):
        LearnableTracker(load_config("ablations/target_aware_mean_side_walk"))


def test_gaussian_draws_are_the_walks_own():
    # the Monte Carlo walk through its draws is the walk that draws for itself, bit for bit (the same tracks)
    particles = torch.tensor([50.0, 60.0, 20.0, 40.0], dtype=torch.float64).expand(1, 300, 4).contiguous()
    noise = torch.tensor([0.25, 0.25, 0.0, 0.0], dtype=torch.float64)
    itself = random_walk(particles, noise, (200, 200), 4.0, torch.Generator().manual_seed(5))
    draws = GaussianDraws(torch.Generator().manual_seed(5))(particles.shape, particles.device, particles.dtype)
    assert torch.equal(random_walk(particles, noise, (200, 200), 4.0, draws=draws), itself)
    assert set(WALK_DRAWS) == {"gaussian", "sobol"}


def test_sobol_draws_put_one_point_in_every_stratum_of_each_axis():
    # 2^m consecutive points of a scrambled Sobol sequence, from its start or any multiple of 2^m on, hold
    # exactly one point in each of the 2^m equal intervals of every axis; the draws are those points through
    # the normal's inverse CDF, so their normal CDF falls once in each of the intervals
    draws = SobolDraws(torch.Generator().manual_seed(2))
    for _ in range(2):  # the first 256 points, then the next 256
        step = draws((1, 256, 4), torch.device("cpu"), torch.float64)
        assert torch.isfinite(step).all()
        strata = (torch.special.ndtr(step[0]) * 256).floor().long()  # (256, 4)
        for axis in range(4):
            assert sorted(strata[:, axis].tolist()) == list(range(256))
    # the same seed, the same draws; another seed, other draws
    again = SobolDraws(torch.Generator().manual_seed(2))((1, 256, 4), torch.device("cpu"), torch.float64)
    other = SobolDraws(torch.Generator().manual_seed(3))((1, 256, 4), torch.device("cpu"), torch.float64)
    first = SobolDraws(torch.Generator().manual_seed(2))((1, 256, 4), torch.device("cpu"), torch.float64)
    assert torch.equal(again, first) and not torch.equal(other, first)
    with pytest.raises(ValueError, match="last dimension of 4"):
        draws((1, 8, 2), torch.device("cpu"), torch.float64)


def test_sobol_walk_varies_less_with_the_seed_and_walks_as_far():
    box = torch.tensor([[50.0, 60.0, 20.0, 40.0]], dtype=torch.float64)
    target = torch.tensor([63.0, 86.0], dtype=torch.float64)  # the object 3 px right, 6 px below the box

    def informative(particles):  # seen with 4 px of noise
        center = particles[..., :2] + particles[..., 2:] / 2
        return -((center - target) ** 2).sum(-1) / (2 * 4.0**2)

    def flat(particles):  # nothing to tell the particles apart: each keeps its index, walking every step
        return torch.zeros(particles.shape[:2], dtype=particles.dtype)

    def runs(walk_draws, score, steps):
        estimates, spreads = [], []
        for seed in range(24):
            config = settings(300, [0.25, 0.25, 0.0, 0.0], walk_draws=walk_draws)
            pf = ParticleFilter(box, (1000, 1000), config, generator=torch.Generator().manual_seed(seed))
            for _ in range(steps):
                estimate = pf.step(score)
            estimates.append(estimate[0, :2])
            spreads.append(pf.particles[0, :, :2].std(dim=0))
        return torch.stack(estimates), torch.stack(spreads).mean(dim=0)

    # the same filter on average: where the object is seen, the estimate is the Monte Carlo walk's
    sobol, _ = runs("sobol", informative, 1)
    monte_carlo, _ = runs("gaussian", informative, 1)
    assert torch.allclose(sobol.mean(0), monte_carlo.mean(0), atol=0.3)
    # ... and the posterior mean worked by hand: the start and one step put the prior at the box's centre with
    # variance 2 (5, 10)^2, the likelihood at the object's with 4^2: the mean moves by 3 x 50 / 66, 6 x 200 / 216
    posterior = torch.tensor([60.0 + 3 * 50 / 66, 80.0 + 6 * 200 / 216], dtype=torch.float64) - box[0, 2:] / 2
    assert torch.allclose(sobol.mean(0), posterior, atol=0.15)
    # the cloud's centre varies with the seed a fraction of the Monte Carlo walk's (0.35 and 0.73 px)
    sobol, sobol_spread = runs("sobol", flat, 5)
    monte_carlo, _ = runs("gaussian", flat, 5)
    assert (sobol.std(0) < 0.1 * monte_carlo.std(0)).all()
    # and after the start and 5 steps the walk has spread sqrt(6) steps of (5, 10) px, as independent steps
    # do: the points of consecutive steps are not paired by index
    assert torch.allclose(sobol_spread, torch.tensor([5.0, 10.0], dtype=torch.float64) * math.sqrt(6), rtol=0.03)


def test_sobol_walk_is_a_config_choice():
    from saltorch.config import load_config
    from saltorch.tracking.learning import draw_noise

    with pytest.raises(ConfigError, match="tracker.walk_draws"):
        load_config(None, ["tracker.walk_draws=halton"])
    config = load_config("ablations/target_aware_sobol_walk")
    assert config.tracker.walk_draws == "sobol" and load_config("target_aware").tracker.walk_draws == "gaussian"
    # the twin's pre-drawn walk is the filter's: the same draws, from the same generator, in the same order
    noise = draw_noise(3, 16, torch.Generator().manual_seed(7), walk_draws="sobol")
    generator = torch.Generator().manual_seed(7)
    draws = SobolDraws(generator)
    first = draws((1, 16, 4), torch.device("cpu"), torch.float32)
    torch.rand(1, 1, generator=generator)  # the first step's resampling offset
    assert torch.equal(noise.walk[0], first) and torch.equal(noise.walk[1], draws((1, 16, 4), torch.device("cpu"), torch.float32))
    with pytest.raises(ValueError, match="walk_draws: expected one of gaussian, sobol"):
        draw_noise(3, 16, walk_draws="halton")


def test_clamp_keeps_centers_in_frame_and_minimum_size():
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

    pf = ParticleFilter(torch.tensor([[40.0, 30.0, 20.0, 20.0]]), (120, 160), settings(200, [0.2, 0.2, 0.0, 0.0]),
                        generator=torch.Generator().manual_seed(5))
    for _ in range(30):
        estimate = pf.step(score)
    assert torch.allclose(estimate[0, :2], target[:2], atol=1.5)


def test_filter_batches_are_independent_and_seeded():
    boxes = torch.tensor([[10.0, 10, 8, 8], [40, 30, 12, 6]])

    def score(particles: torch.Tensor) -> torch.Tensor:
        return -particles[..., 0] / 10

    runs = []
    for _ in range(2):
        pf = ParticleFilter(boxes, (64, 64), settings(50, [0.1] * 4), generator=torch.Generator().manual_seed(6))
        runs.append(torch.stack([pf.step(score) for _ in range(5)]))
    assert torch.equal(runs[0], runs[1])
    single = ParticleFilter(boxes[1:], (64, 64), settings(50, [0.1] * 4), generator=torch.Generator().manual_seed(6))
    assert runs[0].shape == (5, 2, 4) and math.isfinite(single.step(score).sum().item())


def test_ess_fraction_controls_resampling():
    pf = ParticleFilter(torch.tensor([[10.0, 10, 8, 8]]), (64, 64), settings(10, [0.1] * 4, ess_fraction=0.5))
    pf.update(torch.zeros(1, 10))
    assert not pf.resample().item()  # uniform weights: ESS = N
    pf.update(torch.tensor([[10.0] + [0.0] * 9]))
    assert pf.resample().item()
    assert torch.allclose(pf.weights, torch.full((1, 10), 0.1))


def test_bad_input():
    with pytest.raises(ValueError, match=r"\(B, 4\)"):
        ParticleFilter(torch.zeros(4), (10, 10), settings(10, [0.0] * 4))
    with pytest.raises(ValueError, match="positive size"):
        ParticleFilter(torch.tensor([[0.0, 0, 0, 5]]), (10, 10), settings(10, [0.0] * 4))
    with pytest.raises(ConfigError, match="tracker.resample: got 'sorted', allowed: one of 'multinomial'"):
        ParticleFilter(torch.tensor([[1.0, 1, 5, 5]]), (10, 10), TrackerConfig(resample="sorted"))
    pf = ParticleFilter(torch.tensor([[1.0, 1, 5, 5]]), (10, 10), settings(10, [0.0] * 4))
    with pytest.raises(ValueError, match="NaN"):
        pf.update(torch.full((1, 10), float("nan")))
    with pytest.raises(ValueError, match="expected \\(1, 10\\)"):
        pf.update(torch.zeros(1, 9))


# -- soft resampling and the differentiable step ------------------------------------------------------------
def test_soft_resample_with_alpha_one_is_systematic_with_uniform_weights():
    weights = torch.softmax(torch.randn(6, 12, generator=torch.Generator().manual_seed(7)), dim=-1)
    indices, after = soft_resample(weights, 1.0, torch.Generator().manual_seed(8))
    assert torch.equal(indices, systematic_resample(weights, torch.Generator().manual_seed(8)))
    assert torch.equal(after, torch.full_like(weights, 1 / 12))


def test_soft_resample_by_hand_and_alpha_zero_keeps_every_particle():
    weights = torch.tensor([[0.7, 0.1, 0.1, 0.1]], dtype=torch.float64)
    # q = 0.5 w + 0.125 = (0.475, 0.175, 0.175, 0.175), positions (0.5 + j) / 4 -> sources 0, 0, 1, 3
    indices, after = soft_resample(weights, 0.5, offset=torch.tensor([[0.5]]))
    assert indices.tolist() == [[0, 0, 1, 3]]
    ratio = torch.tensor([0.7 / 0.475, 0.7 / 0.475, 0.1 / 0.175, 0.1 / 0.175], dtype=torch.float64)
    assert torch.allclose(after[0], ratio / ratio.sum())
    indices, after = soft_resample(weights, 0.0, torch.Generator().manual_seed(9))
    assert indices.tolist() == [[0, 1, 2, 3]] and torch.allclose(after, weights)


def test_soft_resampled_set_is_an_unbiased_estimate():
    # E[sum_j w'_j f(x_j)] = sum_i w_i f(x_i): averaged over many draws, the reweighted set gives the original
    # weighted mean, while the same draws with uniform weights give the mixture q's mean instead
    generator = torch.Generator().manual_seed(10)
    n, draws = 40, 20000
    weights = torch.softmax(2.0 * torch.randn(1, n, generator=generator, dtype=torch.float64), dim=-1)
    values = (weights[0] / weights.max()).sqrt()  # heavy particles hold large values: q's mean is lower
    target = (weights[0] * values).sum().item()
    indices, after = soft_resample(weights.expand(draws, -1).contiguous(), 0.3, generator)
    estimates = (after * values[indices]).sum(-1)
    naive = values[indices].mean(-1)
    assert estimates.mean().item() == pytest.approx(target, abs=3e-3)
    mixture = (0.3 * weights[0] + 0.7 / n) @ values
    assert naive.mean().item() == pytest.approx(mixture.item(), abs=3e-3)
    assert abs(mixture.item() - target) > 0.03  # the check above tells the two apart


def test_soft_resample_gradient_matches_finite_differences():
    logits = torch.randn(2, 8, generator=torch.Generator().manual_seed(11), dtype=torch.float64, requires_grad=True)
    values = torch.rand(2, 8, generator=torch.Generator().manual_seed(12), dtype=torch.float64)

    def weighted_mean_after(logits):
        # a fresh generator each call: the same offset, so the same indices around the point
        indices, after = soft_resample(torch.softmax(logits, -1), 0.5, torch.Generator().manual_seed(13))
        return (after * values.gather(1, indices)).sum(-1)

    assert torch.autograd.gradcheck(weighted_mean_after, (logits,))
    weighted_mean_after(logits).sum().backward()
    assert logits.grad.abs().min() > 0


def test_soft_resample_bad_input():
    with pytest.raises(ValueError, match="alpha"):
        soft_resample(torch.full((1, 4), 0.25), 1.5)
    with pytest.raises(ValueError, match="offset"):
        soft_resample(torch.full((1, 4), 0.25), 0.5, offset=torch.zeros(2, 1))
    with pytest.raises(ValueError, match="alpha"):
        ParticleFilter(torch.tensor([[1.0, 1, 5, 5]]), (10, 10), settings(10, [0.0] * 4), soft_alpha=-0.1)


def test_random_walk_with_draws_is_reparameterised():
    particles = torch.tensor([[[10.0, 20.0, 8.0, 4.0]]], dtype=torch.float64)
    draws = torch.tensor([[[1.0, -2.0, 0.5, 0.0]]], dtype=torch.float64)
    noise = torch.tensor([0.1, 0.2, 0.1, 0.1], dtype=torch.float64, requires_grad=True)
    moved = random_walk(particles, noise, (100, 100), 1.0, draws=draws)
    assert moved[0, 0].tolist() == pytest.approx([10.8, 18.4, 8.4, 4.0])  # 1 * 0.1 * 8, -2 * 0.2 * 4, 0.5 * 0.1 * 8
    moved.sum().backward()
    assert noise.grad.tolist() == pytest.approx([8.0, -8.0, 4.0, 0.0])
    generator = torch.Generator().manual_seed(14)
    same = random_walk(particles, noise.detach(), (100, 100), 1.0, draws=torch.randn(1, 1, 4, generator=generator,
                                                                                      dtype=torch.float64))
    drawn = random_walk(particles, noise.detach(), (100, 100), 1.0, torch.Generator().manual_seed(14))
    assert torch.equal(same, drawn)
    with pytest.raises(ValueError, match="draws"):
        random_walk(particles, noise, (100, 100), draws=torch.zeros(1, 2, 4))


def _peak_score(particles: torch.Tensor) -> torch.Tensor:
    return -((particles[..., :2] - torch.tensor([30.0, 20.0], dtype=particles.dtype)) ** 2).sum(-1) / 20.0


def test_differentiable_step_with_alpha_one_is_the_plain_step():
    boxes = torch.tensor([[20.0, 15.0, 10.0, 8.0]])
    noise = torch.tensor([0.1, 0.1, 0.02, 0.02])
    plain = ParticleFilter(boxes, (60, 80), settings(30, noise.tolist()), generator=torch.Generator().manual_seed(15))
    particles, weights = plain.particles.clone(), plain.weights.clone()
    generator = torch.Generator().manual_seed(15)
    torch.randn(1, 30, 4, generator=generator)  # the draw the plain filter's start took
    for _ in range(5):
        estimate = plain.step(_peak_score)
        particles, weights, mine = differentiable_step(particles, weights, _peak_score, noise, (60, 80), alpha=1.0,
                                                       generator=generator)
        assert torch.allclose(mine, estimate, atol=1e-5)
        assert torch.allclose(particles, plain.particles) and torch.allclose(weights, plain.weights)


def test_differentiable_step_passes_gradients_to_the_score_and_the_noise():
    gain = torch.tensor(1.0, dtype=torch.float64, requires_grad=True)
    noise = torch.tensor([0.1, 0.1, 0.02, 0.02], dtype=torch.float64, requires_grad=True)
    particles = torch.tensor([[20.0, 15.0, 10.0, 8.0]], dtype=torch.float64).expand(1, 30, 4)
    weights = torch.full((1, 30), 1 / 30, dtype=torch.float64)
    generator = torch.Generator().manual_seed(16)
    for _ in range(3):
        draws, offset = torch.randn(1, 30, 4, generator=generator), torch.rand(1, 1, generator=generator)
        particles, weights, estimate = differentiable_step(
            particles, weights, lambda p: gain * _peak_score(p), noise, (60, 80), alpha=0.5,
            walk_draws=draws, resample_offset=offset,
        )
    (estimate[0, 0] - 30.0).abs().backward()
    assert gain.grad.abs() > 0 and noise.grad[:2].abs().min() > 0
    assert torch.isfinite(noise.grad).all()


def test_particle_filter_soft_alpha_option():
    boxes = torch.tensor([[20.0, 15.0, 10.0, 8.0]])
    noise = torch.tensor([0.1, 0.1, 0.02, 0.02])
    runs = {}
    for alpha in (None, 1.0, 0.5):
        pf = ParticleFilter(boxes, (60, 80), settings(30, noise.tolist()), generator=torch.Generator().manual_seed(17),
                            soft_alpha=alpha)
        runs[alpha] = torch.stack([pf.step(_peak_score) for _ in range(4)])
        if alpha == 0.5:
            pf.resample()
            assert pf.weights.std() > 0 and pf.weights.sum().item() == pytest.approx(1.0)  # ratio weights kept
    assert torch.allclose(runs[1.0], runs[None])  # alpha 1: the default systematic resampling
    assert not torch.allclose(runs[0.5], runs[None])


@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs CUDA")
def test_soft_resample_and_step_on_cuda_match_cpu():
    weights = torch.softmax(torch.randn(3, 20, generator=torch.Generator().manual_seed(18), dtype=torch.float64), -1)
    offset = torch.rand(3, 1, generator=torch.Generator().manual_seed(19), dtype=torch.float64)
    cpu = soft_resample(weights, 0.5, offset=offset)
    cuda = soft_resample(weights.cuda(), 0.5, offset=offset.cuda())
    assert torch.equal(cuda[0].cpu(), cpu[0]) and torch.allclose(cuda[1].cpu(), cpu[1])
    particles = torch.tensor([20.0, 15.0, 10.0, 8.0], dtype=torch.float64).expand(3, 20, 4)
    draws = torch.randn(3, 20, 4, generator=torch.Generator().manual_seed(20), dtype=torch.float64)
    noise = torch.tensor([0.1, 0.1, 0.02, 0.02], dtype=torch.float64)
    results = [
        differentiable_step(particles.to(d), weights.to(d), _peak_score, noise.to(d), (60, 80), walk_draws=draws.to(d),
                            resample_offset=offset.to(d))[2].cpu()
        for d in ("cpu", "cuda")
    ]
    assert torch.allclose(results[0], results[1])


def test_soft_resample_draws_with_any_registered_resampler():
    weights = torch.tensor([[0.7, 0.1, 0.1, 0.1]]).expand(2000, -1).contiguous()
    for name, resampler in RESAMPLERS.items():
        indices, new_weights = soft_resample(weights, 0.5, torch.Generator().manual_seed(3), resampler=resampler)
        # drawn from q = 0.475, 0.175, 0.175, 0.175; each draw of particle 0 weighs w / q = 0.7 / 0.475
        share = (indices == 0).float().mean().item()
        assert share == pytest.approx(0.475, abs=0.02), name
        assert torch.allclose(new_weights.sum(-1), torch.ones(2000))


def test_proposals_replace_the_last_predicted_particles_and_are_weighed_like_them():
    start = torch.tensor([[40.0, 30.0, 10.0, 10.0]])
    generator = torch.Generator().manual_seed(0)
    plain = ParticleFilter(start, (120, 160), settings(20, [0.1, 0.1, 0.0, 0.0]), generator=generator)
    generator = torch.Generator().manual_seed(0)
    mixed = ParticleFilter(start, (120, 160), settings(20, [0.1, 0.1, 0.0, 0.0]), generator=generator)
    target = torch.tensor([[[90.0, 60.0, 10.0, 10.0]]]).expand(1, 3, 4)  # far from every walked particle

    def score(particles):  # a sharp peak at x = 90
        return -((particles[..., 0] - 90.0) ** 2)

    plain_box = plain.step(score)
    box = mixed.step(score, lambda: target)
    assert torch.equal(mixed.particles[:, :17], plain.particles[:, :17])  # the walk's first N - M are kept
    assert torch.equal(mixed.particles[:, 17:], target)
    assert torch.allclose(box, target[:, 0], atol=1e-4) and plain_box[0, 0] < 60  # the proposal wins the weight
    with pytest.raises(ValueError, match=r"proposals: expected \(B=1, M < 20, 4\), got \(1, 20, 4\)"):
        mixed.step(score, lambda: target[:, :1].expand(1, 20, 4))
    with pytest.raises(ConfigError, match="template.proposals: got 300 for tracker.particles 300"):
        from saltorch.config import load_config

        load_config("target_aware", ["template.proposals=300"])


def test_constant_velocity_drifts_the_particles_by_the_estimates_last_move():
    # a score peaked at a target moving (+4, -2) px a frame, tracked with a walk too narrow to keep up: the
    # random-walk filter falls behind, the constant-velocity one drifts by each step's move and stays on it
    start = torch.tensor([[40.0, 50.0, 10.0, 10.0]])
    walk = settings(50, [0.1, 0.1, 0.0, 0.0])
    still = ParticleFilter(start, (160, 200), walk, generator=torch.Generator().manual_seed(1))
    moving = ParticleFilter(start, (160, 200), settings(50, [0.1, 0.1, 0.0, 0.0], motion="constant_velocity"),
                            generator=torch.Generator().manual_seed(1))
    assert torch.equal(moving.drift(), torch.zeros(1, 2))  # no move before the first step
    center = start[0, :2] + 5.0
    for frame in range(1, 21):
        target = start[0, :2] + frame * torch.tensor([4.0, -2.0])

        def score(particles, target=target):
            return -((particles[..., :2] - target) ** 2).sum(dim=-1) / 2.0

        drift = moving.drift()
        still_box, box = still.step(score), moving.step(score)
        # the drift is the estimate's centre's last move, exactly
        assert torch.equal(moving.moved, (box[:, :2] + box[:, 2:] / 2) - center)
        center = box[0, :2] + box[0, 2:] / 2
    assert torch.allclose(drift, torch.tensor([[4.0, -2.0]]), atol=0.5)
    assert (box[0, :2] - target).abs().max() < 1.0 < (still_box[0, :2] - target).abs().max()
    # predict: the particles drifted by the last move, then eq. 15's walk with the filter's own draws
    state = moving.generator.get_state()
    drifted = moving.particles.clone()
    drifted[..., :2] += moving.moved[:, None]
    expected = random_walk(drifted, moving.noise, moving.frame_size, moving.min_size,
                           torch.Generator().set_state(state))
    assert torch.equal(moving.predict(), expected)
    # random_walk: no drift, eq. 15's walk alone
    state = still.generator.get_state()
    expected = random_walk(still.particles, still.noise, still.frame_size, still.min_size,
                           torch.Generator().set_state(state))
    assert still.motion is MOTION_MODELS["random_walk"] and torch.equal(still.predict(), expected)


def test_motion_model_is_one_config_error():
    from saltorch.config import load_config

    with pytest.raises(ConfigError, match="tracker.motion"):
        load_config(None, ["tracker.motion=teleport"])
    from saltorch.tracking.learning import LearnableTracker

    with pytest.raises(ValueError, match="tracker.motion: the constant-velocity drift is not in the twin"):
        LearnableTracker(load_config("configs/ablations/target_aware_constant_velocity.yaml"))


def test_a_move_acts_on_the_walked_particles_before_they_are_weighed():
    start = torch.tensor([[40.0, 30.0, 10.0, 10.0]])
    walked = ParticleFilter(start, (120, 160), settings(20, [0.1, 0.1, 0.0, 0.0]),
                            generator=torch.Generator().manual_seed(0))
    moved = ParticleFilter(start, (120, 160), settings(20, [0.1, 0.1, 0.0, 0.0]),
                           generator=torch.Generator().manual_seed(0))
    seen = []

    def score(particles):
        seen.append(particles.clone())
        return torch.zeros(particles.shape[:2])

    walked.step(score)
    shift = torch.tensor([3.0, -2.0, 0.0, 0.0])
    moved.step(score, move=lambda particles: particles + shift)
    assert torch.equal(seen[1], seen[0] + shift) and torch.equal(moved.particles, seen[1])
    # a move that would leave the frame is clamped as the walk is
    moved.step(score, move=lambda particles: particles + torch.tensor([500.0, 0.0, 0.0, 0.0]))
    assert torch.equal(moved.particles, clamp_boxes(moved.particles, (120, 160), moved.min_size))
    assert (moved.particles[..., 0] > seen[1][..., 0]).all()
