"""Score the variants of the global (spatial distribution) feature on ECSSD, to choose the defaults.

The first ``--images`` ECSSD images (sorted by name), resized so the long side is 320 (area), masks resized
with nearest neighbour. Each map is scored by the per-image maximum F-measure (beta^2 = 0.3, the map taken to
8 bits and thresholded at ``map8 >= t`` for t = 0..255) and by the MAE against the 0/1 mask, both averaged
over the images; ``ms`` is the median time of one call on one frame (batch 1). Plain numpy for the scores.

    OMP_NUM_THREADS=1 /work/venv/bin/python benchmarks/distribution_choices.py [--images 30] [--quick]
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Callable

import numpy as np
import torch
from kornia.color import rgb_to_lab

from saltorch.evaluation.metrics import max_f_measure as saliency_max_f
from saltorch.saliency.features.distribution import color_spatial_distribution, gmm_spatial_distribution
from ecssd import load_ecssd  # benchmarks/ecssd.py, beside this script

LONG_SIDE = 320


def max_f_measure(saliency: np.ndarray, mask: np.ndarray) -> float:
    """Largest F-measure (beta^2 = 0.3) over the 256 thresholds of the 8-bit map:
    saltorch.evaluation.metrics' scorer."""
    return saliency_max_f(torch.from_numpy(np.clip(saliency, 0.0, 1.0)), torch.from_numpy(mask))


def score(
    name: str, make_map: Callable[[torch.Tensor], torch.Tensor], data: list[tuple[torch.Tensor, np.ndarray]]
) -> tuple[str, float, float, float]:
    f_scores, errors, times = [], [], []
    make_map(data[0][0])  # warm-up (allocations, lazy imports)
    for image, mask in data:
        start = time.perf_counter()
        saliency = make_map(image)
        times.append(time.perf_counter() - start)
        saliency = saliency[0, 0].numpy().astype(np.float64)
        f_scores.append(max_f_measure(saliency, mask))
        errors.append(float(np.abs(saliency - mask).mean()))
    row = (name, float(np.mean(f_scores)), float(np.mean(errors)), 1000.0 * float(np.median(times)))
    print(f"{row[0]:<58s} {row[1]:6.3f} {row[2]:6.3f} {row[3]:8.1f}", flush=True)
    return row


def center_prior(image: torch.Tensor) -> torch.Tensor:
    """Reference only: an isotropic Gaussian on the image centre (sigma = 1/4 of each side)."""
    height, width = image.shape[-2:]
    ys = ((torch.arange(height) + 0.5) / height - 0.5) / 0.25
    xs = ((torch.arange(width) + 0.5) / width - 0.5) / 0.25
    return torch.exp(-0.5 * (ys[:, None] ** 2 + xs[None, :] ** 2)).view(1, 1, height, width)


def lab_field(image: torch.Tensor) -> torch.Tensor:
    """Lab scaled to comparable ranges (L / 100, a / 100, b / 100): the GMM standardises with one scale."""
    return rgb_to_lab(image) / 100.0


def variants(quick: bool) -> list[tuple[str, Callable[[torch.Tensor], torch.Tensor]]]:
    out: list[tuple[str, Callable]] = [("reference: centre Gaussian prior", center_prior)]

    def csd(**kwargs):
        return lambda image: color_spatial_distribution(image, **kwargs)

    def gmm(field=lambda image: image, **kwargs):
        return lambda image: gmm_spatial_distribution(field(image), **kwargs)

    out.append(("seg defaults (per-channel ws=96 mean/complement center)", csd()))
    out.append(("gmm defaults (K=5 ws=64 RGB, map at ws, no center)", gmm()))
    # segmentation-based (eq. 6): the spread normalisation x the score x the centre weighting
    for spread in ("sum", "mean"):
        for score_mode in ("inverse", "complement"):
            for center in (False, True):
                out.append(
                    (
                        f"seg ws=128 {spread}/{score_mode} center={center}",
                        csd(working_side=128, spread=spread, score=score_mode, center_weighting=center),
                    )
                )
    # resolution and segmenter settings for the mean / complement reading
    for center in (False, True) if not quick else (True,):
        for side in (None, 240, 160, 96, 64):
            out.append(
                (f"seg ws={side} mean/complement center={center}", csd(working_side=side, center_weighting=center))
            )
        for side in (160, 128, 96):
            out.append(
                (f"seg ws={side} colour-at-once mean/complement center={center}",
                 csd(working_side=side, per_channel=False, center_weighting=center))
            )
        # min_size scaled with the shrink (100 px at 320 covers the same scene area as 16 px at 128)
        out.append(
            (f"seg ws=128 min_size=16 mean/complement center={center}",
             csd(working_side=128, min_size=16, center_weighting=center))
        )
        out.append(
            (f"seg ws=128 min_size=50 mean/complement center={center}",
             csd(working_side=128, min_size=50, center_weighting=center))
        )
        out.append(
            (f"seg ws=128 k=150 mean/complement center={center}",
             csd(working_side=128, k=150, center_weighting=center))
        )
        for levels in (4, 6, 12):
            out.append(
                (f"seg ws=128 palette={levels} mean/complement center={center}",
                 csd(working_side=128, palette_levels=levels, center_weighting=center))
            )
    # GMM ([Liu07]); the map at the working resolution unless "full-res map"
    for center in (False, True):
        for components in (3, 5, 8):
            out.append(
                (f"gmm K={components} ws=64 RGB center={center}", gmm(components=components, center_weighting=center))
            )
        for side in (32, 128):
            out.append((f"gmm K=5 ws={side} RGB center={center}", gmm(working_side=side, center_weighting=center)))
        out.append(
            (f"gmm K=5 ws=64 RGB full-res map center={center}", gmm(center_weighting=center, full_resolution=True))
        )
        out.append((f"gmm K=5 ws=64 RGB 20 iterations center={center}", gmm(iterations=20, center_weighting=center)))
        seeded = lambda image, c=center: gmm_spatial_distribution(  # noqa: E731
            image, center_weighting=c, generator=torch.Generator().manual_seed(0)
        )
        out.append((f"gmm K=5 ws=64 RGB k-means++ seed 0 center={center}", seeded))
        for components in (5, 8):
            out.append(
                (f"gmm K={components} ws=64 Lab center={center}",
                 gmm(field=lab_field, components=components, center_weighting=center))
            )
        out.append(
            (f"gmm K=5 ws=64 Lab full-res map center={center}",
             gmm(field=lab_field, center_weighting=center, full_resolution=True))
        )
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--images", type=int, default=30)
    parser.add_argument("--quick", action="store_true", help="fewer working sides")
    args = parser.parse_args()
    data = load_ecssd(args.images, LONG_SIDE)
    print(f"ECSSD: {len(data)} images, long side {LONG_SIDE}; torch threads {torch.get_num_threads()}")
    print(f"{'variant':<58s} {'max-F':>6s} {'MAE':>6s} {'ms/frame':>8s}")
    with torch.no_grad():
        for name, make_map in variants(args.quick):
            score(name, make_map, data)


if __name__ == "__main__":
    main()
