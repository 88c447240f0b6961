"""Speed of the tracker's pieces: saliency maps per frame, particle scoring and the filter step.

    python benchmarks/tracker_speed.py [--threads N]

Prints medians (torch.utils.benchmark, blocked_autorange) in milliseconds. Run it on a quiet machine: torch's
intra-op threads slow down badly when other processes share the cores.
"""

from __future__ import annotations

import argparse
import platform

import torch
from torch.utils.benchmark import Timer

from saltorch.config import load_config
from saltorch.data import SyntheticClip
from saltorch.tracker import SalientTracker


def median_ms(stmt: str, **globals_) -> float:
    return Timer(stmt, globals=globals_).blocked_autorange(min_run_time=1.0).median * 1000


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--threads", type=int, default=torch.get_num_threads())
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    print(f"# {platform.processor() or platform.machine()}, {args.threads} torch threads, torch {torch.__version__}")
    tracker = SalientTracker(load_config(None))
    print("\n| stage | size | batch | ms per frame |\n|---|---|---|---|")
    for height, width in [(240, 320), (480, 640)]:
        for batch in (1, 8):
            frames = torch.rand(batch, 3, height, width)
            ms = median_ms("tracker.saliency_maps(frames)", tracker=tracker, frames=frames) / batch
            print(f"| saliency maps (fused) | {width}x{height} | {batch} | {ms:.2f} |")
    clip = SyntheticClip("moving_object", seed=0, frames=2)
    frame = clip.frame(1)
    analysis = tracker.analyse(frame[None])
    for particles in (100, 1000):
        tracker = SalientTracker(load_config(None, [f"tracker.particles={particles}"]))
        tracker.init(clip.frame(0), clip.groundtruth[0])
        ms = median_ms("tracker.step(frame, analysis=analysis)", tracker=tracker, frame=frame, analysis=analysis)
        print(f"| filter step ({particles} particles, scoring included) | 320x240 | 1 | {ms:.2f} |")
    clip = SyntheticClip("moving_object", seed=0, frames=120)
    tracker = SalientTracker(load_config(None))
    result = tracker.run(clip)
    seconds = sorted(result.seconds[1:])
    print(f"\nwhole clip (120 synthetic frames, 320x240, 100 particles): median {seconds[len(seconds) // 2] * 1000:.2f} ms "
          f"per frame, {len(result.seconds) / sum(result.seconds):.1f} fps")


if __name__ == "__main__":
    main()
