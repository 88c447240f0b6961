"""Speed of the motion features: ms per frame pair for the torch and OpenCV Lucas-Kanade backends, and the splat.

    OMP_NUM_THREADS=1 python benchmarks/flow_speed.py [--threads 1] [--repeats 15]

320x240 frames (David, or a synthetic texture when ../shared/data is absent), 500 points per frame from
``cv2.goodFeaturesToTrack`` (both backends get the same points), batch 1 and batch 8. The cases run
interleaved, round after round, so that a change in machine load hits all of them alike; each figure is the
median over rounds (the minimum is printed beside it). The load average is printed before and after.
"""

from __future__ import annotations

import argparse
import os
import statistics

import cv2
import numpy as np
import torch

from saltorch.evaluation.experiment import TRACKING_CLIPS
from saltorch.saliency.features.flow import shi_tomasi_points, splat_flow, track_points
from interleaved import interleaved_times  # benchmarks/interleaved.py, beside this script

DATA = TRACKING_CLIPS / "David" / "img"


def frames(count: int) -> torch.Tensor:
    """``count + 1`` consecutive grey 320x240 frames in [0, 1], (count + 1, 1, 240, 320)."""
    if DATA.is_dir():
        images = [cv2.imread(str(DATA / f"{i:04d}.jpg"), cv2.IMREAD_GRAYSCALE) for i in range(1, count + 2)]
        images = [cv2.resize(image, (320, 240)) if image.shape != (240, 320) else image for image in images]
    else:
        rng = np.random.default_rng(0)
        base = cv2.GaussianBlur(rng.random((260, 340)).astype(np.float32), (0, 0), 2.0)
        base = (base - base.min()) / (base.max() - base.min()) * 255
        images = [base[i : i + 240, i : i + 320].astype(np.uint8) for i in range(count + 1)]
    return torch.stack([torch.from_numpy(image).float() / 255.0 for image in images]).unsqueeze(1)


def corners(batch: torch.Tensor, count: int = 500) -> torch.Tensor:
    points = []
    for image in batch[:, 0]:
        found = cv2.goodFeaturesToTrack((image * 255).round().byte().numpy(), count, 0.001, 3).reshape(-1, 2)
        if len(found) < count:  # pad by repeating: a fixed P per batch
            found = np.concatenate([found, found[np.arange(count - len(found)) % len(found)]])
        points.append(torch.from_numpy(found[:count]))
    return torch.stack(points)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--threads", type=int, default=1, help="torch and OpenCV threads (default 1)")
    parser.add_argument("--repeats", type=int, default=15)
    parser.add_argument("--sigma", type=float, default=8.0, help="splat spot std, pixels")
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    cv2.setNumThreads(args.threads)

    video = frames(8)
    prev, next = video[:-1], video[1:]
    points = corners(prev)
    valid = torch.ones(points.shape[:2], dtype=torch.bool)
    moves = torch.randn_like(points)
    cases = {  # name: (callable, frame pairs it handles)
        "torch  LK, batch 1": (lambda: track_points(prev[:1], next[:1], points[:1], backend="torch"), 1),
        "torch  LK, batch 8": (lambda: track_points(prev, next, points, backend="torch"), 8),
        "torch  LK, batch 8, kornia pyramid": (
            lambda: track_points(prev, next, points, backend="torch", pyramid="kornia"), 8),
        "opencv LK, batch 1": (lambda: track_points(prev[:1], next[:1], points[:1], backend="opencv"), 1),
        "opencv LK, batch 8": (lambda: track_points(prev, next, points, backend="opencv"), 8),
        f"splat sigma {args.sigma:g}, batch 1": (
            lambda: splat_flow(points[:1], moves[:1], valid[:1], (240, 320), args.sigma), 1),
        f"splat sigma {args.sigma:g}, batch 8": (
            lambda: splat_flow(points, moves, valid, (240, 320), args.sigma), 8),
        "shi_tomasi_points, batch 8": (lambda: shi_tomasi_points(prev, 500, quality=0.001), 8),
    }  # fmt: skip
    times, load_before, load_after = interleaved_times(cases, args.repeats)

    print(f"320x240, 500 points, {args.threads} thread(s), {args.repeats} rounds; "
          f"load average before {load_before:.2f}, after {load_after:.2f} ({os.cpu_count()} cores)")  # fmt: skip
    for name, values in times.items():
        print(f"  {name:38s} {statistics.median(values):8.2f} ms per frame (pair)   min {min(values):8.2f}")
    ratio = statistics.median(times["torch  LK, batch 8"]) / statistics.median(times["opencv LK, batch 8"])
    print(f"  torch batch 8 / opencv: {ratio:.2f}x per frame pair (target: within 3x)")


if __name__ == "__main__":
    main()
