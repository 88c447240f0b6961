"""A particle filter over boxes (Condensation, PAPER.md section 5), batched over B independent filters.

The filter knows nothing of saliency: :meth:`ParticleFilter.step` takes a function that scores particles.
Resampling schemes and estimators are plain, interchangeable functions (as in filterpy and particles); every
resampler draws its positions and maps them through one inverse CDF. Resampling indices are not
differentiable; :func:`soft_resample` (Karkus et al., "Particle Filter Networks", CoRL 2018) draws from a
mixture of the weights and the uniform and keeps the importance ratio as the new weights, so gradients pass
through the resampling step to the old weights, and :func:`differentiable_step` is one whole filter step
built on it (pre-drawn noise in, no host synchronisation).

Shapes: particles ``(B, N, 4)`` boxes ``(x, y, w, h)``; weights ``(B, N)`` normalised over N.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import torch

from saltorch.config import TrackerConfig, check_section

__all__ = [
    "ESTIMATORS",
    "MOTION_MODELS",
    "RESAMPLERS",
    "WALK_DRAWS",
    "WALK_SCALES",
    "GaussianDraws",
    "ParticleFilter",
    "SobolDraws",
    "best_particle",
    "box_sides",
    "check_alpha",
    "clamp_boxes",
    "constant_velocity",
    "differentiable_step",
    "effective_sample_size",
    "mean_side",
    "multinomial_resample",
    "no_drift",
    "random_walk",
    "residual_resample",
    "resize_boxes",
    "soft_resample",
    "start_particles",
    "stratified_resample",
    "systematic_resample",
    "weighted_mean",
]

Resampler = Callable[[torch.Tensor, torch.Generator | None], torch.Tensor]
Estimator = Callable[[torch.Tensor, torch.Tensor], torch.Tensor]
MotionModel = Callable[[torch.Tensor], torch.Tensor]
WalkScale = Callable[[torch.Tensor], torch.Tensor]
WalkDraws = Callable[[tuple[int, ...], torch.device, torch.dtype], torch.Tensor]


def _inverse_cdf(weights: torch.Tensor, positions: torch.Tensor) -> torch.Tensor:
    """Indices ``i`` with ``cdf[i-1] <= position < cdf[i]``: ``(B, N) x (B, M) -> (B, M)`` long."""
    cdf = weights.cumsum(dim=-1)
    cdf = cdf / cdf[..., -1:]
    return torch.searchsorted(cdf.contiguous(), positions.contiguous(), right=True).clamp(max=weights.shape[-1] - 1)


def _uniform(weights: torch.Tensor, shape: tuple[int, ...], generator: torch.Generator | None) -> torch.Tensor:
    return torch.rand(shape, generator=generator, device=weights.device, dtype=weights.dtype)


def multinomial_resample(weights: torch.Tensor, generator: torch.Generator | None = None) -> torch.Tensor:
    """N independent draws from the weights. ``(B, N) -> (B, N)`` indices."""
    return _inverse_cdf(weights, _uniform(weights, weights.shape, generator))


def stratified_resample(weights: torch.Tensor, generator: torch.Generator | None = None) -> torch.Tensor:
    """One draw in each of N equal strata: positions ``(rand(N) + arange(N)) / N``."""
    n = weights.shape[-1]
    offsets = torch.arange(n, device=weights.device, dtype=weights.dtype)
    return _inverse_cdf(weights, (_uniform(weights, weights.shape, generator) + offsets) / n)


def _systematic_positions(weights: torch.Tensor, offset: torch.Tensor) -> torch.Tensor:
    """``(offset + arange(N)) / N`` for ``offset`` ``(B, 1)`` in [0, 1): ``(B, N)``."""
    n = weights.shape[-1]
    return (offset + torch.arange(n, device=weights.device, dtype=weights.dtype)) / n


def systematic_resample(weights: torch.Tensor, generator: torch.Generator | None = None) -> torch.Tensor:
    """One random offset shared by N evenly spaced positions ``(rand(1) + arange(N)) / N`` (lowest variance
    of the four in practice; the paper's default)."""
    return _inverse_cdf(weights, _systematic_positions(weights, _uniform(weights, (weights.shape[0], 1), generator)))


def residual_resample(weights: torch.Tensor, generator: torch.Generator | None = None) -> torch.Tensor:
    """``floor(N w_i)`` copies of each particle, the remaining draws multinomial on the residual weights."""
    n = weights.shape[-1]
    scaled = weights / weights.sum(dim=-1, keepdim=True) * n
    copies = scaled.floor()
    kept = copies.sum(dim=-1, keepdim=True)  # (B, 1) deterministic copies
    # position j < kept takes the particle whose copy range holds j; the rest come from the residuals
    slots = torch.arange(n, device=weights.device, dtype=weights.dtype).expand_as(weights)
    deterministic = torch.searchsorted(copies.cumsum(dim=-1).contiguous(), slots.contiguous(), right=True)
    residual = scaled - copies
    # where nothing is left over (every N w_i an integer) any draw is unused: keep the CDF well defined
    residual = torch.where(residual.sum(-1, keepdim=True) > 0, residual, torch.ones_like(residual))
    drawn = multinomial_resample(residual, generator)
    return torch.where(slots < kept, deterministic.clamp(max=n - 1), drawn)


RESAMPLERS: dict[str, Resampler] = {
    "multinomial": multinomial_resample,
    "stratified": stratified_resample,
    "systematic": systematic_resample,
    "residual": residual_resample,
}


def check_alpha(alpha: float) -> float:
    """``alpha`` of :func:`soft_resample` as a float in [0, 1], or a ValueError naming it."""
    if isinstance(alpha, bool) or not isinstance(alpha, (int, float)) or not 0.0 <= alpha <= 1.0:
        raise ValueError(f"alpha: expected a number in [0, 1], got {alpha!r}")
    return float(alpha)


def soft_resample(
    weights: torch.Tensor,
    alpha: float,
    generator: torch.Generator | None = None,
    *,
    offset: torch.Tensor | None = None,
    resampler: Resampler | None = None,
) -> tuple[torch.Tensor, torch.Tensor]:
    """Soft resampling (Karkus et al. 2018): draw from ``q = alpha w + (1 - alpha) / N``, reweight by ``w / q``.

    The indices are systematic draws (:func:`systematic_resample`) from ``q``, or ``resampler``'s (any of
    :data:`RESAMPLERS`, drawing from ``generator``); the new weight of the particle
    drawn at slot j is ``w_i / q_i`` for its source i, normalised over the N slots. The indices carry no
    gradient, the new weights do, to the old weights: a loss on the filter's later estimates reaches the
    scores that made the weights. ``alpha = 1`` is plain systematic resampling (``q = w``, uniform weights
    after, no gradient through them); ``alpha = 0`` keeps every particle once with its weight (no
    resampling); in between, the smaller ``alpha``, the more gradient and the less the resampling fights
    degeneracy.

    Args:
        weights: ``(B, N)`` normalised weights.
        alpha: in [0, 1].
        generator: the source of the systematic offset (when ``offset`` is None).
        offset: ``(B, 1)`` the systematic offset in [0, 1) to use instead of drawing one (a reparameterised,
            deterministic step; the same draw :func:`systematic_resample` would take from ``generator``).
        resampler: another scheme than systematic (``None`` or :func:`systematic_resample`: systematic).

    Returns:
        ``indices`` ``(B, N)`` long and ``new_weights`` ``(B, N)`` normalised, in ``weights``' dtype.

    Example:
        >>> weights = torch.tensor([[0.7, 0.1, 0.1, 0.1]])
        >>> indices, new_weights = soft_resample(weights, 0.5, offset=torch.tensor([[0.5]]))
        >>> indices.tolist(), [round(w, 3) for w in new_weights[0].tolist()]  # q = 0.475, 0.175, 0.175, 0.175
        ([[0, 0, 1, 3]], [0.36, 0.36, 0.14, 0.14])
    """
    alpha = check_alpha(alpha)
    if weights.dim() != 2:
        raise ValueError(f"weights: expected (B, N), got {tuple(weights.shape)}")
    n = weights.shape[-1]
    proposal = alpha * weights + (1.0 - alpha) / n
    if resampler is not None and resampler is not systematic_resample:
        if offset is not None:
            raise ValueError("offset: only systematic resampling takes a pre-drawn offset")
        indices = resampler(proposal.detach(), generator)
        ratio = (weights / proposal.clamp(min=torch.finfo(weights.dtype).tiny)).gather(-1, indices)
        return indices, ratio / ratio.sum(dim=-1, keepdim=True)
    if offset is None:
        offset = _uniform(weights, (weights.shape[0], 1), generator)
    elif offset.shape != (weights.shape[0], 1):
        raise ValueError(f"offset: expected (B={weights.shape[0]}, 1), got {tuple(offset.shape)}")
    indices = _inverse_cdf(proposal.detach(), _systematic_positions(proposal.detach(), offset.to(weights)))
    # a zero-weight particle is never drawn from q = w (alpha = 1), but 0 / 0 must not leak a NaN if it were
    ratio = (weights / proposal.clamp(min=torch.finfo(weights.dtype).tiny)).gather(-1, indices)
    return indices, ratio / ratio.sum(dim=-1, keepdim=True)


def effective_sample_size(weights: torch.Tensor) -> torch.Tensor:
    """``1 / sum(w^2)`` of normalised weights ``(B, N) -> (B,)``: N for uniform weights, 1 for one particle."""
    return 1.0 / (weights * weights).sum(dim=-1)


def weighted_mean(particles: torch.Tensor, weights: torch.Tensor) -> torch.Tensor:
    """Weighted mean box ``(B, 4)``."""
    return (particles * weights.unsqueeze(-1).to(particles.dtype)).sum(dim=1)


def best_particle(particles: torch.Tensor, weights: torch.Tensor) -> torch.Tensor:
    """The particle of largest weight ``(B, 4)``."""
    index = weights.argmax(dim=-1)
    return particles[torch.arange(particles.shape[0], device=particles.device), index]


ESTIMATORS: dict[str, Estimator] = {"mean": weighted_mean, "best": best_particle}


def resize_boxes(boxes: torch.Tensor, factor: float) -> torch.Tensor:
    """``boxes`` ``(..., 4)`` scaled by ``factor`` about their centres (a scale step)."""
    center, size = boxes[..., :2] + boxes[..., 2:] / 2, boxes[..., 2:] * factor
    return torch.cat([center - size / 2, size], dim=-1)


def clamp_boxes(boxes: torch.Tensor, frame_size: tuple[int, int], min_size: float) -> torch.Tensor:
    """Keep boxes at least ``min_size`` and at most the frame on each side, their centres inside the frame."""
    height, width = frame_size
    w = boxes[..., 2].clamp(min=min_size, max=max(width, min_size))
    h = boxes[..., 3].clamp(min=min_size, max=max(height, min_size))
    x = torch.maximum(torch.minimum(boxes[..., 0], width - w / 2), -w / 2)
    y = torch.maximum(torch.minimum(boxes[..., 1], height - h / 2), -h / 2)
    return torch.stack([x, y, w, h], dim=-1)


def no_drift(moved: torch.Tensor) -> torch.Tensor:
    """Eq. 15's zero-mean walk: no drift whatever the estimate did, ``(B, 2) -> (B, 2)`` zeros."""
    return torch.zeros_like(moved)


def constant_velocity(moved: torch.Tensor) -> torch.Tensor:
    """The second-order dynamics of colour particle filters (Perez et al. 2002, Nummiaro et al. 2003): every
    particle drifts by the estimate's last move ``moved`` ``(B, 2)`` (x, y pixels) before the walk, so a target
    in steady motion is met where it will be, not where it was."""
    return moved


MOTION_MODELS: dict[str, MotionModel] = {"random_walk": no_drift, "constant_velocity": constant_velocity}
"""The particles' drift before the walk (``tracker.motion``): ``drift(moved (B, 2)) -> (B, 2)`` pixels, from the
estimate's last move (its centre's, zero on a filter's first step)."""


def box_sides(boxes: torch.Tensor) -> torch.Tensor:
    """Eq. 15's walk scaled to each box's own sides: ``(..., 4) -> (..., 4)`` ``(w, h, w, h)``."""
    # by slicing: a list index is a host tensor, copied to the device (a blocking copy on CUDA)
    return boxes[..., 2:4].tile(2)


def mean_side(boxes: torch.Tensor) -> torch.Tensor:
    """The position's walk scaled to the mean of each box's sides in x and y alike, the size's to its own
    sides: ``(..., 4) -> (..., 4)`` ``(m, m, w, h)``, ``m = (w + h) / 2``. The template's window grows by the
    mean side in x and y alike (Staple's padding), and a thin target then moves across its thin side as far
    as along its long one."""
    sides = boxes[..., 2:4]
    return torch.cat([sides.mean(dim=-1, keepdim=True).expand_as(sides), sides], dim=-1)


WALK_SCALES: dict[str, WalkScale] = {"sides": box_sides, "mean_side": mean_side}
"""What the walk's deviations are fractions of (``tracker.walk_scale``): ``scale(boxes (..., 4)) -> (..., 4)``
pixels per unit of ``motion_noise`` in x, y, w and h."""


class GaussianDraws:
    """Eq. 15's walk drawn by Monte Carlo: independent standard normal draws from ``generator``, ``draws(shape,
    device, dtype) -> shape`` (:func:`random_walk` draws with it when it is given no draws)."""

    def __init__(self, generator: torch.Generator | None = None) -> None:
        self.generator = generator

    def __call__(self, shape: tuple[int, ...], device: torch.device, dtype: torch.dtype) -> torch.Tensor:
        return torch.randn(shape, generator=self.generator, device=device, dtype=dtype)


class SobolDraws:
    """The walk drawn by randomised quasi-Monte Carlo: standard normal draws made from one scrambled Sobol
    sequence (torch's :class:`~torch.quasirandom.SobolEngine`, seeded from ``generator``) through the normal's
    inverse CDF, as quasi-Monte Carlo particle filters draw their moves (Guo and Wang 2006). A step's ``B N``
    draws are the sequence's next points, which cover the walk's every axis evenly (``2^m`` consecutive points
    put one in each of ``2^m`` equal strata of the unit interval), so the cloud's spread and centre vary less
    from one seed to the next than under independent draws.

    The points are handed to the particles in an order drawn from ``generator`` every step: a particle keeps
    its index from one step to the next (resampled onto itself), and points of one index in consecutive
    blocks of a Sobol sequence are strongly correlated (in x, about 0.99 for blocks of 128), so in sequence
    order a particle would walk by their sum, twice as far as the walk.

    The last dimension of ``shape`` is the sequence's (``dimension``: 4, x, y, w, h); every call continues
    the sequence.

    Example:
        >>> draws = SobolDraws(torch.Generator().manual_seed(0))
        >>> step = draws((1, 1024, 4), torch.device("cpu"), torch.float64)
        >>> bool(step.mean(dim=1).abs().max() < 0.01), bool(((step.std(dim=1) - 1).abs() < 0.01).all())
        (True, True)
    """

    def __init__(self, generator: torch.Generator | None = None, dimension: int = 4) -> None:
        self.generator = generator
        self.device = generator.device if generator is not None else torch.device("cpu")
        seed = int(torch.randint(2**31 - 1, (1,), generator=generator, device=self.device))
        self.engine = torch.quasirandom.SobolEngine(dimension, scramble=True, seed=seed)
        self.dimension = dimension

    def __call__(self, shape: tuple[int, ...], device: torch.device, dtype: torch.dtype) -> torch.Tensor:
        if shape[-1] != self.dimension:
            raise ValueError(f"shape: expected a last dimension of {self.dimension}, got {tuple(shape)}")
        count = math.prod(shape[:-1])
        # the order on the generator's device, the points taken there (a CUDA order brought to the host would
        # wait for the device every step)
        order = torch.randperm(count, generator=self.generator, device=self.device)
        points = self.engine.draw(count, dtype=torch.float64).to(self.device)[order]
        # the engine's points are multiples of 2 ** -30 in [0, 1): their dyadic cells' centres, never 0 or 1,
        # map to finite draws (at most 6.1 deviations)
        return torch.special.ndtri(points + 2.0**-31).reshape(shape).to(device=device, dtype=dtype)


WALK_DRAWS: dict[str, Callable[[torch.Generator | None], WalkDraws]] = {"gaussian": GaussianDraws, "sobol": SobolDraws}
"""How the walk's standard normal draws are made (``tracker.walk_draws``): ``factory(generator) -> draws``,
``draws(shape, device, dtype) -> shape``; a filter makes one when it starts."""


def random_walk(
    particles: torch.Tensor,
    noise: torch.Tensor,
    frame_size: tuple[int, int],
    min_size: float = 4.0,
    generator: torch.Generator | None = None,
    *,
    draws: torch.Tensor | None = None,
    scale_of: WalkScale = box_sides,
) -> torch.Tensor:
    """Eq. 15: ``X_t = X_{t-1} + v``, ``v ~ N(0, Sigma)``, Sigma scaled to each box.

    Reparameterised, ``v = draws * noise * scale_of(particles)`` (``(w, h, w, h)``): differentiable in
    ``particles`` and ``noise`` (a learnable noise scale gets a gradient), and a deterministic function when
    ``draws`` is given.

    Args:
        particles: ``(B, N, 4)``.
        noise: ``(4,)`` standard deviations of x, y, w, h as fractions of ``scale_of`` each particle (one of
            :data:`WALK_SCALES`; :func:`box_sides`: its (w, h, w, h)).
        frame_size: ``(H, W)``: boxes are clamped by :func:`clamp_boxes`.
        draws: ``(B, N, 4)`` standard normal draws to use instead of drawing from ``generator``.

    Returns:
        ``(B, N, 4)`` moved particles.
    """
    scale = scale_of(particles) * noise.to(particles)
    if draws is None:
        step = GaussianDraws(generator)(particles.shape, particles.device, particles.dtype)
    elif draws.shape != particles.shape:
        raise ValueError(f"draws: expected {tuple(particles.shape)} like the particles, got {tuple(draws.shape)}")
    else:
        step = draws.to(particles)
    return clamp_boxes(particles + step * scale, frame_size, min_size)


def differentiable_step(
    particles: torch.Tensor,
    weights: torch.Tensor,
    score: Callable[[torch.Tensor], torch.Tensor],
    noise: torch.Tensor,
    frame_size: tuple[int, int],
    *,
    alpha: float = 0.5,
    min_size: float = 4.0,
    generator: torch.Generator | None = None,
    walk_draws: torch.Tensor | None = None,
    resample_offset: torch.Tensor | None = None,
    estimator: Estimator = weighted_mean,
    resampler: Resampler | None = None,
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """One filter step that gradients pass through: soft resample, random walk, weigh, estimate.

    The order and the random draws are :meth:`ParticleFilter.step`'s (resampling offset first, then the
    walk), so with ``alpha = 1`` and the same generator it moves the particles as the plain filter with
    systematic resampling does. Every op stays on the particles' device and nothing is read back to the host
    (no NaN check, unlike :meth:`ParticleFilter.update`), so the step can be captured by ``torch.compile``
    and queued on a GPU frame after frame.

    Args:
        particles: ``(B, N, 4)``; weights: ``(B, N)`` normalised.
        score: ``particles (B, N, 4) -> (B, N)`` log-likelihoods (differentiable, e.g. in learnable gains).
        noise: ``(4,)`` random-walk scale (:func:`random_walk`), may require grad.
        frame_size: ``(H, W)``.
        alpha: :func:`soft_resample`'s mixture weight.
        walk_draws: ``(B, N, 4)`` standard normal draws; resample_offset: ``(B, 1)`` uniform: pre-drawn noise
            (both None: drawn from ``generator``).
        estimator: ``(particles, weights) -> (B, 4)``; :func:`weighted_mean` is differentiable in both.
        resampler: the scheme :func:`soft_resample` draws with (``None``: systematic, with
            ``resample_offset``); another one draws from ``generator``.

    Returns:
        ``(particles (B, N, 4), weights (B, N), estimate (B, 4))``.
    """
    indices, weights = soft_resample(weights, alpha, generator, offset=resample_offset, resampler=resampler)
    particles = particles.gather(1, indices.unsqueeze(-1).expand(-1, -1, 4))
    particles = random_walk(particles, noise, frame_size, min_size, generator, draws=walk_draws)
    # a weight that underflowed to 0 keeps a finite log (and a finite gradient) instead of -inf
    log_weights = weights.clamp(min=torch.finfo(weights.dtype).tiny).log() + score(particles).to(weights.dtype)
    weights = torch.softmax(log_weights, dim=-1)
    return particles, weights, estimator(particles, weights)


def start_particles(
    boxes: torch.Tensor,
    num_particles: int,
    noise: torch.Tensor,
    frame_size: tuple[int, int],
    min_size: float,
    generator: torch.Generator | None = None,
    draws: torch.Tensor | None = None,
    scale_of: WalkScale = box_sides,
) -> tuple[torch.Tensor, torch.Tensor]:
    """A filter's start: every particle at its box ``(B, 4)`` (clamped to the frame and ``min_size``), spread
    by one random-walk step (``draws`` or ``generator``, :func:`random_walk` with ``scale_of``), uniform
    weights.

    Returns:
        ``particles`` ``(B, N, 4)`` and ``weights`` ``(B, N)``, in the boxes' dtype.
    """
    start = clamp_boxes(boxes, frame_size, min_size)
    particles = start.unsqueeze(1).expand(-1, num_particles, -1).contiguous()
    particles = random_walk(particles, noise, frame_size, min_size, generator, draws=draws, scale_of=scale_of)
    weights = torch.full(particles.shape[:2], 1.0 / num_particles, device=boxes.device, dtype=boxes.dtype)
    return particles, weights


class ParticleFilter:
    """B independent particle filters over boxes: predict, update, resample, estimate.

    Args:
        boxes: ``(B, 4)`` initial boxes; every particle starts there, spread by one random-walk step
            (:func:`start_particles`).
        frame_size: ``(H, W)`` that boxes are clamped to.
        config: the ``tracker`` section (:class:`~saltorch.config.TrackerConfig`): ``particles`` (N, the
            paper uses 100), ``motion_noise`` (random-walk standard deviations as fractions of (w, h, w, h)),
            ``min_size``, ``resample`` (a key of :data:`RESAMPLERS`), ``estimate`` (a key of
            :data:`ESTIMATORS`), ``ess_fraction`` (resample when the effective sample size is under
            ``ess_fraction * N``; 1: always); ``None``: the config's defaults.
        generator: the source of every random draw (same seed, same track).
        resampler: any function ``(weights, generator) -> indices`` to use instead of ``config.resample``.
        estimator: any function ``(particles, weights) -> (B, 4)`` instead of ``config.estimate``.
        soft_alpha: ``None`` (default): the resampler, uniform weights after. A number in [0, 1]:
            :func:`soft_resample` with that ``alpha`` instead (drawing with the resampler), its ratio weights
            kept, so a score that carries gradients passes them through the resampling step.

    Example:
        >>> from saltorch.config import TrackerConfig
        >>> pf = ParticleFilter(torch.tensor([[10.0, 10.0, 8.0, 8.0]]), (64, 64), TrackerConfig(particles=50),
        ...                     generator=torch.Generator().manual_seed(0))
        >>> pf.particles.shape, pf.resampler is systematic_resample
        (torch.Size([1, 50, 4]), True)
    """

    def __init__(
        self,
        boxes: torch.Tensor,
        frame_size: tuple[int, int],
        config=None,
        *,
        generator: torch.Generator | None = None,
        resampler: Resampler | None = None,
        estimator: Estimator | None = None,
        soft_alpha: float | None = None,
    ) -> None:
        settings = check_section(TrackerConfig() if config is None else config, "tracker")
        if boxes.dim() != 2 or boxes.shape[-1] != 4:
            raise ValueError(f"boxes: expected (B, 4), got {tuple(boxes.shape)}")
        if not torch.isfinite(boxes).all() or (boxes[:, 2:] <= 0).any():
            raise ValueError(f"boxes: expected finite boxes with positive size, got {boxes.tolist()}")
        if len(settings.motion_noise) != 4:
            raise ValueError(f"tracker.motion_noise: expected 4 numbers (x, y, w, h), got {settings.motion_noise}")
        self.noise = torch.tensor(settings.motion_noise, dtype=boxes.dtype, device=boxes.device)
        self.base_noise = self.noise.clone()  # eq. 15's walk; a policy may widen noise from it
        self.frame_size, self.min_size = frame_size, settings.min_size
        self.resampler = RESAMPLERS[settings.resample] if resampler is None else resampler
        self.estimator = ESTIMATORS[settings.estimate] if estimator is None else estimator
        self.motion = MOTION_MODELS[settings.motion]
        self.walk_scale = WALK_SCALES[settings.walk_scale]
        self.moved = boxes.new_zeros(boxes.shape[0], 2)  # (B, 2) the estimate's last move, pixels
        self._last_center = boxes[:, :2] + boxes[:, 2:] / 2
        self.ess_fraction = settings.ess_fraction
        self.generator = generator
        self.soft_alpha = None if soft_alpha is None else check_alpha(soft_alpha)
        self.draws = WALK_DRAWS[settings.walk_draws](generator)
        self.particles, self.weights = start_particles(
            boxes, settings.particles, self.noise, frame_size, self.min_size, generator, scale_of=self.walk_scale,
            draws=self.draws((boxes.shape[0], settings.particles, 4), boxes.device, boxes.dtype)
        )

    @classmethod
    def from_config(cls, config, boxes: torch.Tensor, frame_size: tuple[int, int],
                    generator: torch.Generator | None = None) -> ParticleFilter:
        """The filter a whole :class:`~saltorch.config.Config` asks for (its ``tracker`` section)."""
        return cls(boxes, frame_size, config.tracker, generator=generator)

    @property
    def num_particles(self) -> int:
        return self.particles.shape[1]

    def drift(self) -> torch.Tensor:
        """``(B, 2)`` the motion model's drift of this step (``tracker.motion``), pixels."""
        return self.motion(self.moved)

    def predict(self) -> torch.Tensor:
        """The particles moved by the motion model's drift and one random-walk step (does not change the
        filter)."""
        drifted = torch.cat([self.particles[..., :2] + self.drift()[:, None], self.particles[..., 2:]], dim=-1)
        return random_walk(drifted, self.noise, self.frame_size, self.min_size, self.generator,
                           scale_of=self.walk_scale, draws=self.draws(drifted.shape, drifted.device, drifted.dtype))

    def update(self, log_likelihood: torch.Tensor) -> None:
        """Multiply the weights by ``exp(log_likelihood)`` ``(B, N)`` and normalise (in log space)."""
        if log_likelihood.shape != self.weights.shape:
            raise ValueError(f"log_likelihood: expected {tuple(self.weights.shape)}, got {tuple(log_likelihood.shape)}")
        log_w = self.weights.log() + log_likelihood.to(self.weights.dtype)
        # a particle scored NaN is a bug upstream; dropping it silently would hide it
        if torch.isnan(log_w).any():
            raise ValueError("log_likelihood contains NaN")
        self.weights = torch.softmax(log_w, dim=-1)

    def resample(self, force: bool = False) -> torch.Tensor:
        """Resample the filters whose ESS fell under ``ess_fraction * N`` (all with ``force``): ``(B,)`` mask."""
        needed = effective_sample_size(self.weights) < self.ess_fraction * self.num_particles
        if force:
            needed = torch.ones_like(needed)
        if self.ess_fraction >= 1.0:
            needed = torch.ones_like(needed)
        if self.soft_alpha is None:
            indices = self.resampler(self.weights, self.generator)
            after = torch.full_like(self.weights, 1.0 / self.num_particles)
        else:
            indices, after = soft_resample(self.weights, self.soft_alpha, self.generator, resampler=self.resampler)
        chosen = self.particles.gather(1, indices.unsqueeze(-1).expand(-1, -1, 4))
        self.particles = torch.where(needed[:, None, None], chosen, self.particles)
        self.weights = torch.where(needed[:, None], after, self.weights)
        return needed

    def estimate(self) -> torch.Tensor:
        return self.estimator(self.particles, self.weights)

    def step(self, score: Callable[[torch.Tensor], torch.Tensor],
             proposals: Callable[[], torch.Tensor] | None = None,
             move: Callable[[torch.Tensor], torch.Tensor] | None = None) -> torch.Tensor:
        """One frame: resample (where needed), predict, weigh by ``score(particles) -> (B, N)`` log-likelihoods,
        and return the estimate ``(B, 4)``. ``proposals() -> (B, M, 4)``: boxes drawn from a proposal beyond
        the walk (the correlation filter's peak) that take the place of the last ``M`` predicted particles,
        weighed by ``score`` like the others. ``move(particles) -> particles``: the particles moved after the
        prediction and before they are weighed (MCPF's move toward the correlation filter's modes)."""
        self.resample()
        self.particles = self.predict()
        if proposals is not None:
            drawn = proposals().to(self.particles)
            if drawn.dim() != 3 or drawn.shape[0] != self.particles.shape[0] or drawn.shape[-1] != 4 \
                    or drawn.shape[1] >= self.num_particles:
                raise ValueError(f"proposals: expected (B={self.particles.shape[0]}, M < {self.num_particles}, 4), "
                                 f"got {tuple(drawn.shape)}")
            count = drawn.shape[1]
            drawn = clamp_boxes(drawn, self.frame_size, self.min_size)
            self.particles = torch.cat([self.particles[:, : self.num_particles - count], drawn], dim=1)
        if move is not None:
            self.particles = clamp_boxes(move(self.particles).to(self.particles), self.frame_size, self.min_size)
        self.update(score(self.particles))
        estimate = self.estimate()
        center = estimate[:, :2] + estimate[:, 2:] / 2
        self.moved, self._last_center = center - self._last_center, center
        return estimate
