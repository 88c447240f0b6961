"""target_aware in the got10k toolkit: a whole sequence through the adapter's ``track`` against the toolkit's
own loop of ``init`` and ``update``, beside OpenCV's CSRT.

    python benchmarks/toolkit_speed.py [--rounds 8]

The first 120 images of tlp_CarChase2 (640x360) and of David (320x240), as the toolkit's experiments hand a
sequence to a tracker (the image files and the first box, 1-based):

- ``SaltorchTracker("target_aware").track``: the sequence tracked as ``SalientTracker.run`` tracks a clip,
  the images read ahead in a second thread, which is also the steps' spare core (the config's one torch
  thread on a machine of two cores or more);
- ``got10k.trackers.Tracker.track`` on the same adapter: the toolkit's loop, each image opened, then
  ``init`` or ``update`` (frame by frame, with the tracker's own spare core);
- OpenCV's CSRT at 2 threads on the same images, through the same loop (saltorch's comparison tracker
  ``csrt`` in a got10k ``Tracker``), at their own size.

Prints for each the median over the rounds of the wall ms a frame (images read and decoded included) and of
the ms a frame the toolkit reports (its ``times``: the tracker's calls alone, which its fps come from), and
CSRT's over it. The two ways of target_aware give the same boxes (checked here too). Run it on a quiet
machine; it needs the toolkit (``pip install 'saltorch[got10k]'``).
"""

from __future__ import annotations

import os
import platform
import statistics
import sys
import time

import cv2
import numpy as np
import torch

try:
    from got10k.trackers import Tracker
except ImportError as error:
    sys.exit(f"benchmarks/toolkit_speed.py needs the got10k toolkit ({error}): pip install 'saltorch[got10k]'")

from saltorch.config import load_config
from saltorch.data.base import frame_tensor
from saltorch.data.groundtruth import read_groundtruth
from saltorch.evaluation.experiment import TRACKING_CLIPS, available_cores
from saltorch.integrations.got10k import SaltorchTracker
from saltorch.tracking.registry import build_tracker
from interleaved import parse_rounds  # benchmarks/interleaved.py, beside this script

CLIPS = ("tlp_CarChase2", "David")
FRAMES = 120
ONE_BASED = torch.tensor([1.0, 1.0, 0.0, 0.0])


class ToolkitLoop(Tracker):
    """One of saltorch's comparison trackers (``build_tracker``: OpenCV's CSRT through ``OpenCVTracker``, as
    every evaluation runs it) in the toolkit's loop: each PIL image made a frame as the adapter makes it, the
    boxes 1-based."""

    def __init__(self, name: str) -> None:
        super().__init__(name=name, is_deterministic=True)
        self.tracker = build_tracker(name, load_config(None, ["tracker.init=groundtruth"]))

    def _frame(self, image) -> torch.Tensor:
        return frame_tensor(np.asarray(image), (image.height, image.width))  # its own size

    def init(self, image, box) -> None:
        self.tracker.init(self._frame(image), torch.tensor(box, dtype=torch.float32) - ONE_BASED)

    def update(self, image) -> np.ndarray:
        return (self.tracker.step(self._frame(image)).box + ONE_BASED).numpy().astype(np.float64)


def main() -> int:
    rounds = parse_rounds(__doc__.splitlines()[0], TRACKING_CLIPS, CLIPS)
    if rounds is None:
        return 2
    cores = available_cores()
    opencv_threads = cv2.getNumThreads()
    print(f"# {platform.processor() or platform.machine()}, {cores} cores, torch {torch.__version__}, OpenCV "
          f"{cv2.__version__}; {FRAMES} images a sequence; {rounds} rounds")
    try:
        for name in CLIPS:
            folder = TRACKING_CLIPS / name
            files = sorted(str(path) for path in (folder / "img").glob("*.jpg"))[:FRAMES]
            box = read_groundtruth(folder / "groundtruth_rect.txt")[0] + np.array([1, 1, 0, 0])  # as written

            def adapter_track():
                return SaltorchTracker("target_aware").track(files, box)

            def toolkit_loop():
                return Tracker.track(SaltorchTracker("target_aware"), files, box)

            def csrt():
                cv2.setNumThreads(2)
                try:
                    return ToolkitLoop("csrt").track(files, box)
                finally:
                    cv2.setNumThreads(opencv_threads)

            ways = {"target_aware, the adapter's `track` (images read ahead)": adapter_track,
                    "target_aware, the toolkit's loop of `init` / `update`": toolkit_loop,
                    "OpenCV CSRT, 2 threads, the toolkit's loop": csrt}
            if not np.array_equal(adapter_track()[0], toolkit_loop()[0]):
                print(f"{name}: the adapter's track gave other boxes than the toolkit's loop", file=sys.stderr)
                return 1
            walls: dict[str, list[float]] = {label: [] for label in ways}
            reported: dict[str, list[float]] = {label: [] for label in ways}
            for run in ways.values():  # warm up
                run()
            load_before = os.getloadavg()[0]
            for _ in range(rounds):
                for label, run in ways.items():
                    started = time.perf_counter()
                    _, times = run()
                    walls[label].append((time.perf_counter() - started) * 1e3 / len(files))
                    reported[label].append(float(np.sum(times)) * 1e3 / len(files))
            csrt_label = list(ways)[-1]
            print(f"\n{name}, {FRAMES} images; load {load_before:.1f} before, {os.getloadavg()[0]:.1f} after\n")
            print("| run | wall ms a frame | CSRT / it | ms a frame the toolkit reports | CSRT / it |\n|---|---|---|---|---|")
            for label in ways:
                wall_ratio = statistics.median(c / v for c, v in zip(walls[csrt_label], walls[label]))
                reported_ratio = statistics.median(c / v for c, v in zip(reported[csrt_label], reported[label]))
                print(f"| {label} | {statistics.median(walls[label]):.1f} | {wall_ratio:.2f} | "
                      f"{statistics.median(reported[label]):.1f} | {reported_ratio:.2f} |")
    finally:
        cv2.setNumThreads(opencv_threads)
    return 0


if __name__ == "__main__":
    sys.exit(main())
