"""What reading frames ahead gains target_aware on a 640x360 dev clip, at a thread count, beside OpenCV's CSRT.

    python benchmarks/read_ahead_speed.py [--threads N] [--rounds 8]

Whole runs of configs/target_aware.yaml on tlp_CarChase2 (its first 120 frames, at their own size, from the true
first box), with the frames read in turn (``track_frames`` over ``clip.frames()``) and read ahead
(``tracker.read_ahead(clip.frames())``: each frame's reading, grey levels, edge map, scene-cut change and
colour bins made in a second thread while the frame before is tracked), and CSRT at the same size; the runs go
round by round (``--rounds``). Prints each one's median ms a frame and the median over the rounds of CSRT's
time over its own. ``SalientTracker.reads_ahead`` turns reading ahead on where the torch threads leave a core
free; this is the measurement behind that choice. The two ways give the same boxes (checked here too).
"""

from __future__ import annotations

import argparse
import platform
import statistics
import sys

import cv2
import torch

from saltorch.config import load_config
from saltorch.data import open_clip
from saltorch.evaluation.experiment import TRACKING_CLIPS
from saltorch.tracking.protocol import track_frames
from saltorch.tracking.registry import build_tracker, run_tracker
from saltorch.tracking.tracker import SalientTracker
from interleaved import interleaved_times  # benchmarks/interleaved.py, beside this script

CLIP = TRACKING_CLIPS / "tlp_CarChase2"
FRAMES = 120


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--threads", type=int, default=torch.get_num_threads(), help="torch and OpenCV threads")
    parser.add_argument("--rounds", type=int, default=8, help="rounds of the three runs")
    args = parser.parse_args()
    if not CLIP.is_dir():
        print(f"{CLIP}: not there (../shared/data): nothing to measure", file=sys.stderr)
        return 2
    threads = args.threads
    cv2.setNumThreads(threads)
    clip = open_clip(str(CLIP), max_side=640).slice(0, FRAMES)
    start = clip.groundtruth[0]
    config = load_config("target_aware", [f"threads={threads}", "tracker.init=groundtruth"])
    csrt = load_config(None, [f"threads={threads}", "tracker.init=groundtruth", "data.max_side=640"])

    def in_turn():  # init sets torch's threads to the config's
        return track_frames(SalientTracker(config), clip.frames(), start)

    def ahead():
        tracker = SalientTracker(config)
        return track_frames(tracker, tracker.read_ahead(clip.frames()), start)

    if not torch.equal(in_turn().boxes, ahead().boxes):
        print("the frames read ahead gave other boxes than the frames read in turn", file=sys.stderr)
        return 1
    cases = {"target_aware, frames read in turn": (in_turn, FRAMES),
             "target_aware, frames read ahead": (ahead, FRAMES),
             "OpenCV CSRT": (lambda: run_tracker(build_tracker("csrt", csrt), clip, start), FRAMES)}
    times, load_before, load_after = interleaved_times(cases, args.rounds)
    height, width = clip.frame_size
    print(f"# {platform.processor() or platform.machine()}, {threads} threads (torch and OpenCV), torch "
          f"{torch.__version__}; {CLIP.name}, {FRAMES} frames at {width}x{height}; {args.rounds} rounds; load "
          f"{load_before:.1f} before, {load_after:.1f} after\n")
    print("| run | median ms a frame | CSRT / it (rounds' median) |\n|---|---|---|")
    for name, values in times.items():
        ratio = statistics.median(c / v for c, v in zip(times["OpenCV CSRT"], values))
        print(f"| {name} | {statistics.median(values):.1f} | {ratio:.2f} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
