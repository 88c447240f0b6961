"""The live source against the batch run: the same clip tracked from its image folder and as a video given to
``--source`` (issue 13, item 12: the live source reaches the batch run's fps).

    python benchmarks/live_speed.py [--clip ../shared/data/tracking/Crossing] [--config configs/default.yaml]
                                    [--threads 2] [--repeats 3]

The clip's frames are first written as an mp4 at their native size (what a camera or a stream gives). Each
round then runs, interleaved, ``run.track_clip`` on the folder and ``run.track_stream`` on the video, both from
the clip's true first box, with ``output.video`` and ``output.plots`` off (the writing both share); it prints
per case the median of the rounds of the tracker's fps (``metrics.json``'s, frames over the seconds between
boxes) and of the wall fps of the whole call (frames over its wall time: opening, reading, tracking, writing
the result folder, and for the live source its ``input.mp4``). Run it on a quiet machine.
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import sys
import tempfile
import time
from pathlib import Path

import cv2

from saltorch.config import load_config
from saltorch.data import read_groundtruth
from saltorch.evaluation.experiment import TRACKING_CLIPS
from saltorch.run import track_clip, track_stream

ROOT = Path(__file__).resolve().parents[1]


def write_video(clip_folder: Path, path: Path) -> int:
    """The clip's frames as an mp4 at their native size; returns the frame count."""
    images = sorted((clip_folder / "img").glob("*.jpg"))
    first = cv2.imread(str(images[0]))
    height, width = first.shape[:2]
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"mp4v"), 25.0, (width, height))
    for image in images:
        writer.write(cv2.imread(str(image)))
    writer.release()
    return len(images)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--clip", type=Path, default=TRACKING_CLIPS / "Crossing")
    parser.add_argument("--config", type=Path, default=ROOT / "configs" / "default.yaml")
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    if not (args.clip / "groundtruth_rect.txt").is_file():
        print(f"live_speed: {args.clip}: not an annotated clip folder (../shared/data beside the repo?)",
              file=sys.stderr)
        return 2
    with tempfile.TemporaryDirectory() as scratch:
        scratch = Path(scratch)
        video = scratch / f"{args.clip.name}.mp4"
        frames = write_video(args.clip, video)
        overrides = [f"data.path={args.clip}", f"threads={args.threads}", "tracker.init=groundtruth",
                     "output.video=false", "output.plots=false"]
        config = load_config(args.config, [*overrides, f"output.dir={scratch / 'out'}"])
        x, y, w, h = read_groundtruth(args.clip / "groundtruth_rect.txt")[0].tolist()  # 0-based
        first_box = [x + 1, y + 1, w, h]  # --init-box's 1-based original pixels

        def folder():
            return track_clip(config, show_progress=False, overwrite=True)

        def live():
            return track_stream(config, str(video), show_progress=False, overwrite=True, init_box=first_box)

        cases = {"folder (batch run)": folder, "--source video (live)": live}
        tracker_fps: dict[str, list[float]] = {name: [] for name in cases}
        wall_fps: dict[str, list[float]] = {name: [] for name in cases}
        load_before = os.getloadavg()[0]
        for _ in range(args.repeats):
            for name, run in cases.items():
                started = time.perf_counter()
                _, metrics = run()
                wall_fps[name].append(frames / (time.perf_counter() - started))
                tracker_fps[name].append(metrics["fps"])
        load_after = os.getloadavg()[0]
    print(f"{args.clip.name}, {frames} frames, {args.config.name}, {args.threads} threads, medians of "
          f"{args.repeats} interleaved rounds; {platform.processor() or platform.machine()}, "
          f"{os.cpu_count()} cores, load {load_before:.1f} -> {load_after:.1f}")
    print("| case | tracker fps (metrics.json) | wall fps (whole call) |")
    print("|---|---|---|")
    for name in cases:
        print(f"| {name} | {statistics.median(tracker_fps[name]):.1f} | {statistics.median(wall_fps[name]):.1f} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
