"""What the second core gains target_aware, beside OpenCV's CSRT at one and at two threads.

    python benchmarks/spare_core_speed.py [--rounds 8]

Whole runs of configs/target_aware.yaml (120 frames of tlp_CarChase2, 640x360, and of David, 320x240, at their
own size, from the true first box), each way of using a machine's cores:

- one torch thread, the frames read in turn (``track_frames`` over ``clip.frames()`` inside
  ``cores.in_turn()``: one core);
- one torch thread, the frames read ahead in a second thread (``tracker.read_ahead``) and nothing else there;
- one torch thread, frames given one at a time (``init`` / ``step``, as a toolkit's adapter does) with the
  tracker's own spare core: each frame's edge map beside its bins, and the steps' parts as below;
- one torch thread and its spare core (``tracker.run``, the config's own ``threads: 1`` on a machine of two
  cores or more): the second thread reads the frames ahead and takes half of the scale search's windows and of
  the colour integral histogram's running sums (``saltorch.tracking.cores``), and a confident frame's template
  update runs there on into the next frame until its models are read;
- the same, each update waited for at the end of its frame (as before 422b74f: ``ObjectAttention.adapt``
  followed by ``models_ready`` for these runs);
- two torch threads, frames read in turn (``threads=2``: what ``run`` does where two torch threads fill two
  cores; other boxes, as the thread count decides the rounding);

and CSRT at the same size with ``cv2.setNumThreads(1)`` and ``(2)``. The runs go round by round (``--rounds``).
Prints each one's median ms a frame, and the medians over the rounds of its time over ``run``'s and of CSRT's
time at two threads over its own.
The one-thread ways give the same boxes (checked here too). Run it on a quiet machine of two cores or
more.
"""

from __future__ import annotations

import platform
import statistics
import sys

import cv2
import torch

from saltorch.config import load_config
from saltorch.data import open_clip
from saltorch.evaluation.experiment import TRACKING_CLIPS, available_cores
from saltorch.tracking.attention import ObjectAttention
from saltorch.tracking.cores import in_turn
from saltorch.tracking.protocol import track_frames
from saltorch.tracking.registry import build_tracker, run_tracker
from saltorch.tracking.tracker import SalientTracker
from interleaved import interleaved_times, parse_rounds  # benchmarks/interleaved.py, beside this script

CLIPS = ("tlp_CarChase2", "David")
FRAMES = 120
CSRT_TWO = "OpenCV CSRT, 2 threads"
RUN = "target_aware, 1 thread and its spare core (`run`)"


def cases_of(clip) -> dict[str, tuple]:
    start = clip.groundtruth[0]
    one = load_config("target_aware", ["threads=1", "tracker.init=groundtruth"])
    two = load_config("target_aware", ["threads=2", "tracker.init=groundtruth"])
    csrt = load_config(None, ["tracker.init=groundtruth", "data.max_side=640"])

    def read_in_turn(config=one):  # init sets torch's threads to the config's
        with in_turn():
            return track_frames(SalientTracker(config), clip.frames(), start)

    def ahead():
        tracker = SalientTracker(one)
        with in_turn():
            return track_frames(tracker, tracker.read_ahead(clip.frames()), start)

    def frame_by_frame():
        return track_frames(SalientTracker(one), clip.frames(), start)

    def spare_core():
        return SalientTracker(one).run(clip, start)

    def update_waited_for():
        adapt = ObjectAttention.adapt

        def adapt_and_wait(self, *args, **kwargs):
            adapt(self, *args, **kwargs)
            self.models_ready()

        ObjectAttention.adapt = adapt_and_wait
        try:
            return SalientTracker(one).run(clip, start)
        finally:
            ObjectAttention.adapt = adapt

    def csrt_at(threads: int):
        def run():
            cv2.setNumThreads(threads)
            return run_tracker(build_tracker("csrt", csrt), clip, start)
        return run

    return {"target_aware, 1 thread, frames read in turn": (read_in_turn, FRAMES),
            "target_aware, 1 thread, frames read ahead": (ahead, FRAMES),
            "target_aware, 1 thread, frame by frame (`init` / `step`) and its own spare core": (frame_by_frame, FRAMES),
            RUN: (spare_core, FRAMES),
            "target_aware, 1 thread and its spare core, each update waited for at its frame's end": (update_waited_for, FRAMES),
            "target_aware, 2 threads, frames read in turn": (lambda: read_in_turn(two), FRAMES),
            "OpenCV CSRT, 1 thread": (csrt_at(1), FRAMES),
            CSRT_TWO: (csrt_at(2), FRAMES)}


def main() -> int:
    rounds = parse_rounds(__doc__.splitlines()[0], TRACKING_CLIPS, CLIPS)
    if rounds is None:
        return 2
    cores = available_cores()
    if cores < 2:
        print(f"this process has {cores} core: the spare core needs two", file=sys.stderr)
        return 2
    opencv_threads = cv2.getNumThreads()
    print(f"# {platform.processor() or platform.machine()}, {cores} cores, torch {torch.__version__}, OpenCV "
          f"{cv2.__version__}; {FRAMES} frames a clip; {rounds} rounds")
    try:
        for name in CLIPS:
            clip = open_clip(str(TRACKING_CLIPS / name), max_side=640).slice(0, FRAMES)
            cases = cases_of(clip)
            one_thread = [run().boxes for label, (run, _) in cases.items() if label.startswith("target_aware, 1 ")]
            if not all(torch.equal(boxes, one_thread[0]) for boxes in one_thread[1:]):
                print(f"{name}: the one-thread ways gave other boxes than the frames read in turn", file=sys.stderr)
                return 1
            times, load_before, load_after = interleaved_times(cases, rounds)
            height, width = clip.frame_size
            print(f"\n{name}, {width}x{height}; load {load_before:.1f} before, {load_after:.1f} after\n")
            print("| run | median ms a frame | it / `run` (rounds' median) | CSRT at 2 threads / it (rounds' median) |\n"
                  "|---|---|---|---|")
            for label, values in times.items():
                over_run = statistics.median(v / r for v, r in zip(values, times[RUN]))
                ratio = statistics.median(c / v for c, v in zip(times[CSRT_TWO], values))
                print(f"| {label} | {statistics.median(values):.1f} | {over_run:.3f} | {ratio:.2f} |")
    finally:
        cv2.setNumThreads(opencv_threads)
    return 0


if __name__ == "__main__":
    sys.exit(main())
