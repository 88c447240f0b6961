"""Speed of the motion features (eqs. 7-9) and the statistics behind the static / motion selection (section 3).

    OMP_NUM_THREADS=1 python benchmarks/motion_speed.py [--threads 1] [--repeats 15]
    OMP_NUM_THREADS=1 python benchmarks/motion_speed.py --selection [--frames 200]

Speed (default): 320x240 frames (David, or a synthetic clip when ../shared/data is absent), 500 Shi-Tomasi
points per frame, batch 1 and batch 8: the dense motion field (:func:`saltorch.saliency.features.flow.motion_field`:
points, Lucas-Kanade with the torch or the OpenCV backend, splat) per frame pair; each motion feature map of
:data:`saltorch.saliency.fusion.MOTION_FEATURES` and all of them together (:meth:`MotionSaliency.feature_maps`) on those
fields, with the default config's ``flow`` and ``features.motion`` sections; the selection statistics and the saliency-ratio weights.
The cases run interleaved, round after round, so that a change in machine load hits all of them alike; each
figure is the median over rounds in ms per frame (pair), the minimum beside it. The load average is printed
before and after. The team target: all motion maps together under 25 ms per 320x240 frame at batch 1.

Selection (``--selection``): for synthetic clips of every scenario (seeds 0 and 1) and the real clips of
../shared/data/tracking (long side 320), the quantiles (5, 25, 50, 75, 95 %) of the border and whole-image
frame differences of :func:`saltorch.saliency.fusion.frame_difference_motion`, and the share of frames for which
:func:`saltorch.saliency.fusion.select_features` chooses the motion set, at the default thresholds and at a few others.
"""

from __future__ import annotations

import argparse
import os
import statistics

import cv2
import numpy as np
import torch

from saltorch.data.synthetic import SCENARIOS, SyntheticClip
from saltorch.evaluation.experiment import TRACKING_CLIPS
from saltorch.saliency.features.flow import motion_field
from saltorch.saliency.fusion import (
    DEFAULT_BORDER_THRESHOLD,
    DEFAULT_WHOLE_THRESHOLD,
    MOTION,
    MOTION_FEATURES,
    MotionSaliency,
    frame_difference_motion,
    saliency_ratio_weights,
    select_features,
)
from interleaved import interleaved_times  # benchmarks/interleaved.py, beside this script

TRACKING = TRACKING_CLIPS


def rgb_frames(count: int) -> torch.Tensor:
    """``count + 1`` consecutive RGB 320x240 frames in [0, 1], (count + 1, 3, 240, 320)."""
    folder = TRACKING / "David" / "img"
    if folder.is_dir():
        images = [cv2.imread(str(folder / f"{i:04d}.jpg"))[..., ::-1] for i in range(1, count + 2)]
        images = [cv2.resize(image, (320, 240)) if image.shape[:2] != (240, 320) else image for image in images]
        return torch.stack([torch.from_numpy(image.copy()).permute(2, 0, 1).float() / 255.0 for image in images])
    return SyntheticClip("moving_object", seed=0, frames=count + 1).batch()


def speed(args: argparse.Namespace) -> None:
    torch.set_num_threads(args.threads)
    cv2.setNumThreads(args.threads)
    video = rgb_frames(8)
    prev, next = video[:-1], video[1:]
    saliency = MotionSaliency()  # what configs/default.yaml runs
    settings = (saliency.flow, saliency.motion)
    gray_prev, gray_next = (0.299 * f[:, :1] + 0.587 * f[:, 1:2] + 0.114 * f[:, 2:] for f in (prev, next))
    fields = saliency.motion_field(prev, next)
    boxes = torch.tensor([[120.0, 60.0, 60.0, 90.0]]).repeat(8, 1)
    maps = saliency.feature_maps(fields)

    def field_of(batch: int, backend: str):
        return lambda: motion_field(gray_prev[:batch], gray_next[:batch], "shi_tomasi", backend, max_points=500)

    cases = {}  # name: (callable, frame pairs it handles)
    for batch in (1, 8):
        cases[f"motion_field torch,  batch {batch}"] = (field_of(batch, "torch"), batch)
        cases[f"motion_field opencv, batch {batch}"] = (field_of(batch, "opencv"), batch)
    for batch in (1, 8):
        for name, operator in saliency.operators.items():
            cases[f"{name}, batch {batch}"] = ((lambda op=operator, b=batch: op(fields[:b])), batch)
        cases[f"all motion maps, batch {batch}"] = ((lambda b=batch: saliency.feature_maps(fields[:b])), batch)
        cases[f"MotionSaliency (field + maps), batch {batch}"] = ((lambda b=batch: saliency(prev[:b], next[:b])), batch)
        difference = lambda b=batch: frame_difference_motion(prev[:b], next[:b])  # noqa: E731
        cases[f"frame_difference_motion, batch {batch}"] = (difference, batch)
        weights = lambda b=batch: saliency_ratio_weights(maps[:b], boxes[:b])  # noqa: E731
        cases[f"saliency_ratio_weights, batch {batch}"] = (weights, batch)

    times, load_before, load_after = interleaved_times(cases, args.repeats)

    source = "David" if (TRACKING / "David").is_dir() else "synthetic moving_object"
    print(f"320x240 ({source}), 500 points, {args.threads} thread(s), {args.repeats} rounds; "
          f"load average before {load_before:.2f}, after {load_after:.2f} ({os.cpu_count()} cores)")  # fmt: skip
    print(f"settings: {settings}")
    for name, values in times.items():
        print(f"  {name:44s} {statistics.median(values):8.2f} ms per frame (pair)   min {min(values):8.2f}")
    total = statistics.median(times["all motion maps, batch 1"])
    print(f"  all motion maps at batch 1: {total:.1f} ms (target: under 25 ms)")


def _quantiles(values: np.ndarray) -> str:
    return " ".join(f"{v:.4f}" for v in np.percentile(values, [5, 25, 50, 75, 95]))


def _differences(clip, frames: int) -> tuple[np.ndarray, np.ndarray]:
    count = min(frames, len(clip))
    border, whole = [], []
    for start in range(0, count - 1, 32):
        batch = clip.batch(start, min(count, start + 33))
        b, w = frame_difference_motion(batch[:-1], batch[1:])
        border.append(b)
        whole.append(w)
    return torch.cat(border).numpy(), torch.cat(whole).numpy()


def selection(args: argparse.Namespace) -> None:
    torch.set_num_threads(args.threads)
    defaults = (DEFAULT_BORDER_THRESHOLD, DEFAULT_WHOLE_THRESHOLD)
    thresholds = [defaults, (0.002, 0.0001), (0.005, 0.0001), (0.003, 0.0003)]
    clips = [SyntheticClip(scenario, seed=seed) for scenario in SCENARIOS for seed in (0, 1)]  # each its own length
    if TRACKING.is_dir():
        from saltorch.data.clips import FolderClip

        clips += [FolderClip(folder, max_side=320) for folder in sorted(TRACKING.iterdir()) if folder.is_dir()]
    header = "  ".join(f"b<{b:g},w>{w:g}" for b, w in thresholds)
    print(f"frame differences (smoothing 2 px, band 0.1 of the short side), quantiles 5/25/50/75/95 %; "
          f"share of frames choosing motion at: {header}")  # fmt: skip
    for clip in clips:
        border, whole = _differences(clip, args.frames)
        shares = []
        for b, w in thresholds:
            codes = select_features(torch.from_numpy(border), torch.from_numpy(whole), b, w)
            shares.append(f"{(codes == MOTION).float().mean().item():5.2f}")
        name = clip.name.replace("synthetic-", "")
        print(f"  {name:24s} border [{_quantiles(border)}]  whole [{_quantiles(whole)}]  motion {' '.join(shares)}")
        if isinstance(clip, SyntheticClip) and clip.scenario in ("moving_object", "camera_pan"):
            centers = clip.groundtruth[: len(border) + 1, :2] + clip.groundtruth[: len(border) + 1, 2:] / 2
            speed_px = (centers[1:] - centers[:-1]).norm(dim=-1).numpy()
            codes = select_features(torch.from_numpy(border), torch.from_numpy(whole)).numpy()
            moving = speed_px > 0.5
            print(f"  {'':24s} object moving > 0.5 px on {moving.mean():.2f} of the pairs; motion chosen on "
                  f"{(codes[moving] == MOTION).mean():.2f} of those")  # fmt: skip


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--threads", type=int, default=1, help="torch and OpenCV threads (default 1)")
    parser.add_argument("--repeats", type=int, default=15)
    parser.add_argument("--selection", action="store_true", help="print the selection statistics instead")
    parser.add_argument("--frames", type=int, default=200, help="frames per clip for --selection")
    args = parser.parse_args()
    selection(args) if args.selection else speed(args)


if __name__ == "__main__":
    main()
