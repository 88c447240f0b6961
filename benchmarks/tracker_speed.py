"""Speed of the tracker's pieces: saliency maps per frame, particle scoring and the filter step.

    python benchmarks/tracker_speed.py [--threads N] [--rounds R]

Prints medians (torch.utils.benchmark, blocked_autorange) in milliseconds for the pieces, then the whole
tracker's mean wall time per frame (``TrackResult.seconds``, whose sum is the run's wall time) at 100, 1,000
and 10,000 particles, on the synthetic clip and on David (when ../shared/data is there), then frames per second
of whole runs of the tracker with configs/default.yaml, configs/target_aware.yaml, its ablation with the size
in whole steps, its fHOG-only ablation, its DSST scale-filter, FFT-fast-grid and all-FFT variants and of
OpenCV's CSRT on the same clips (fps = frames / wall seconds of ``run``, the median of ``--rounds`` runs, 5 by
default, interleaved round by round, and each tracker's fps over CSRT's in the same round), each tracker on
the frames at its config's ``data.max_side``: on the 320x240 clips (the synthetic one, David) every tracker
sees the same frames; on a 640x360 dev clip (tlp_CarChase2) target_aware tracks them at their own size and
default at 320, and CSRT runs at both (the ratio is over CSRT at the clips' own size).
``--threads N`` is what every tracker may use in the whole runs: CSRT at N OpenCV threads, a saltorch config
at N torch threads or at its own ``threads`` where that is lower (target_aware's 1, and its spare core where
the process has more cores than that: pin the process, ``taskset -c 0``, to compare on one core).
Run it on a quiet machine: torch's intra-op threads slow down badly when other processes share the cores.
"""

from __future__ import annotations

import platform
import statistics
import time
from collections.abc import Callable
from pathlib import Path

import cv2
import torch
from torch.utils.benchmark import Timer

from saltorch.config import load_config
from saltorch.data import Clip, SyntheticClip, open_clip
from saltorch.evaluation.experiment import TRACKING_CLIPS, available_cores
from saltorch.tracking.registry import build_tracker, run_tracker
from saltorch.tracking.tracker import SalientTracker
from interleaved import parse_threads_and_rounds  # benchmarks/interleaved.py, beside this script


DAVID = TRACKING_CLIPS / "David"
VGA = TRACKING_CLIPS / "tlp_CarChase2"  # 640x360: a dev clip tracked at its own size by target_aware
OWN_SIZE = 640  # a long side no dev clip exceeds: the frames at their own size
CSRT = "OpenCV CSRT"
CONFIGS = Path(__file__).resolve().parents[1] / "configs"
WHOLE_RUNS = 5  # runs of each tracker on each clip in the fps table (--rounds); the median is printed


def sequential_ms(tracker: SalientTracker, clip) -> float:
    """Mean ms per frame of the tracker with no overlap: each batch's maps, then its frames' steps."""
    started, previous, done = time.perf_counter(), None, 0
    for frames in clip.batches(tracker.config.tracker.batch_frames):
        batch = tracker.analyze(frames, previous)
        for index, frame in enumerate(frames):
            start = tracker.initial_box(clip) if done == 0 else None
            if done == 0:
                tracker.init(frame, start, analysis=batch.frame(index))
            else:
                tracker.step(frame, analysis=batch.frame(index))
            done += 1
        previous = frames[-1]
    return (time.perf_counter() - started) / done * 1000


def whole_run_seconds(trackers: list[tuple[str, str, Path | None, list[str]]], overrides: list[str],
                      clip_at: Callable[[int], Clip], threads: int,
                      rounds: int = WHOLE_RUNS) -> tuple[dict[str, list[float]], dict[str, Clip]]:
    """Wall seconds of ``rounds`` whole runs (``run_tracker``: reading the frames and tracking them) of
    a fresh tracker each, ``trackers`` ``(label, name, config path, its own overrides)``, each on
    ``clip_at(max_side)`` at its config's ``data.max_side``, from that clip's true first box, after one warm-up
    run each on 3 frames. The runs go round by round (each tracker once a round), so that a change in the
    machine's load hits every tracker alike. Returns the seconds and the clip of each label.

    ``threads`` is what each tracker may use: OpenCV's (CSRT) is set to it for these runs, then put back; a
    saltorch config runs at its own thread count (``threads``, on which its boxes depend) where that is
    lower (target_aware's one, with its spare core where the process has a second: :meth:`SalientTracker.run`),
    at ``threads`` otherwise.
    """
    configs = {}
    for label, _, path, own in trackers:
        settings = [*overrides, *own, "tracker.init=groundtruth"]
        own_threads = load_config(path, settings).threads
        configs[label] = load_config(path, [*settings, f"threads={min(own_threads, threads)}"])
    opened = {side: clip_at(side) for side in {config.data.max_side for config in configs.values()}}
    clips = {label: opened[config.data.max_side] for label, config in configs.items()}
    opencv_threads = cv2.getNumThreads()
    cv2.setNumThreads(threads)
    try:
        for label, name, _, _ in trackers:
            clip = clips[label]
            run_tracker(build_tracker(name, configs[label]), clip.slice(0, 3), clip.groundtruth[0])  # warm-up
        seconds: dict[str, list[float]] = {label: [] for label, _, _, _ in trackers}
        for _ in range(rounds):
            for label, name, _, _ in trackers:
                clip = clips[label]
                tracker = build_tracker(name, configs[label])
                started = time.perf_counter()
                run_tracker(tracker, clip, clip.groundtruth[0])
                seconds[label].append(time.perf_counter() - started)
    finally:
        cv2.setNumThreads(opencv_threads)
    return seconds, clips


def median_ms(stmt: str, **globals_) -> float:
    return Timer(stmt, globals=globals_).blocked_autorange(min_run_time=1.0).median * 1000


def main() -> None:
    threads, rounds = parse_threads_and_rounds(__doc__.splitlines()[0], WHOLE_RUNS)
    cores = available_cores()
    print(f"# {platform.processor() or platform.machine()}, {cores} core{'s' * (cores != 1)}, {threads} torch "
          f"thread{'s' * (threads != 1)}, torch {torch.__version__}")
    threading = [f"threads={threads}"]  # the tracker runs at its config's thread count
    tracker = SalientTracker(load_config(None, threading))
    print("\n| stage | size | batch | ms per frame |\n|---|---|---|---|")
    for height, width in [(240, 320), (480, 640)]:
        for batch in (1, 8):
            frames = torch.rand(batch, 3, height, width)
            ms = median_ms("tracker.saliency_maps(frames)", tracker=tracker, frames=frames) / batch
            print(f"| saliency maps (fused) | {width}x{height} | {batch} | {ms:.2f} |")
    clip = SyntheticClip("moving_object", seed=0, frames=2)
    frame = clip.frame(1)
    analysis = tracker.analyze(frame[None])
    for particles in (100, 1000, 10000):
        tracker = SalientTracker(load_config(None, [*threading, f"tracker.particles={particles}"]))
        tracker.init(clip.frame(0), clip.groundtruth[0])
        ms = median_ms("tracker.step(frame, analysis=analysis)", tracker=tracker, frame=frame, analysis=analysis)
        print(f"| filter step ({particles} particles, scoring included) | 320x240 | 1 | {ms:.2f} |")
    print("\n## the whole tracker, per frame (maps, fusion, filter, attention check), 320x240\n")
    print("`run` computes the next batch's maps in a second thread while it filters this batch; 'sequential' is")
    print("the same work in sequence (init / step per frame over maps computed batch by batch first).\n")
    print("| clip | particles | mean ms per frame | fps | mean / mean at 100 |\n|---|---|---|---|---|")
    clips = [("synthetic moving_object (still camera: motion set)", SyntheticClip("moving_object", seed=0, frames=120), [])]
    if DAVID.is_dir():
        # David is 320x240: the tracker's working size (data.max_side 320), as for the synthetic clip
        clips.append(("David, first 120 frames (hand-held camera: static set)",
                      open_clip(str(DAVID), max_side=320).slice(0, 120),
                      ["tracker.init=groundtruth"]))
    for name, clip, overrides in clips:
        reference = None
        for particles in (100, 1000, 10000):
            tracker = SalientTracker(load_config(None, [*threading, *overrides, f"tracker.particles={particles}"]))
            tracker.run(clip.slice(0, 3))  # warm-up
            seconds = tracker.run(clip).seconds[1:]
            mean = statistics.fmean(seconds) * 1000
            reference = reference or mean
            print(f"| {name} | {particles} | {mean:.1f} | {1000 / mean:.1f} | {mean / reference:.2f} |")
            if particles == 100:
                mean = sequential_ms(tracker, clip)
                print(f"| {name}, sequential | {particles} | {mean:.1f} | {1000 / mean:.1f} | |")

    print("\n## whole runs: the tracker's configs and OpenCV CSRT, frames per second\n")
    print(f"fps = frames / wall seconds of a whole run (frames read and tracked), median of {rounds} runs, the")
    print("trackers' runs interleaved round by round; / CSRT: the median over the rounds of the run's fps over")
    print("CSRT's in the same round, and the lowest and highest round's. Every tracker starts from the true first")
    print(f"box, on the frames at its config's data.max_side; {threads} torch threads (the config's `threads`)")
    lent = f"{cores} cores here, a spare core lent" if cores > 1 else "one core here, no spare core"
    print(f"or its own where lower (target_aware's 1; {lent}), CSRT with")
    print(f"cv2.setNumThreads({threads}).\n")
    print("| clip | tracker | frames | size | median wall s | fps | / CSRT | rounds' / CSRT |")
    print("|---|---|---|---|---|---|---|---|")
    trackers = [("saltorch, configs/default.yaml", "saltorch", CONFIGS / "default.yaml", []),
                ("saltorch, configs/target_aware.yaml", "saltorch", CONFIGS / "target_aware.yaml", []),
                # what the interpolated size costs: the size in whole steps (its update reuses the best window's
                # spectrum; the interpolated size crops, describes and transforms its own)
                ("saltorch, ablations/target_aware_no_scale_interpolation.yaml", "saltorch",
                 CONFIGS / "ablations" / "target_aware_no_scale_interpolation.yaml", []),
                # what the Colour Names cost: the same tracker on fHOG cells alone
                ("saltorch, ablations/target_aware_no_color_names.yaml", "saltorch",
                 CONFIGS / "ablations" / "target_aware_no_color_names.yaml", []),
                # what the scale search costs: the size found by DSST's scale filter, not by 5 whole windows
                ("saltorch, ablations/target_aware_dsst_scale.yaml", "saltorch",
                 CONFIGS / "ablations" / "target_aware_dsst_scale.yaml", []),
                # what the prime sides of the cell grid cost: the FFT-fast grid
                ("saltorch, ablations/target_aware_smooth_grid.yaml", "saltorch",
                 CONFIGS / "ablations" / "target_aware_smooth_grid.yaml", []),
                # what the FFTs on those sides cost: the same tracker with torch's FFT on every side (tracks
                # moved by rounding alone, on the clips with a side the FFT is slow on)
                ("saltorch, ablations/target_aware_fft_transform.yaml", "saltorch",
                 CONFIGS / "ablations" / "target_aware_fft_transform.yaml", []),
                # CSRT reads no saltorch setting but the working size: at the clips' own size (target_aware's
                # long side), and at the paper's 320
                (CSRT, "csrt", None, [f"data.max_side={OWN_SIZE}"]),
                ("OpenCV CSRT at a long side of 320", "csrt", None, ["data.max_side=320"])]
    whole = [(name, (lambda side, clip=clip: clip), overrides) for name, clip, overrides in clips]
    if VGA.is_dir():
        whole.append((f"{VGA.name}, first 120 frames (640x360: a drone's view of a car)",
                      lambda side: open_clip(str(VGA), max_side=side).slice(0, 120), []))
    for name, clip_at, overrides in whole:
        seconds, clips_of = whole_run_seconds(trackers, overrides, clip_at, threads, rounds)
        for label, _, _, _ in trackers:
            clip = clips_of[label]
            height, width = clip.frame_size
            ratios = [c / s for s, c in zip(seconds[label], seconds[CSRT])]
            median = statistics.median(seconds[label])
            print(f"| {name} | {label} | {len(clip)} | {width}x{height} | {median:.2f} | {len(clip) / median:.1f} | "
                  f"{statistics.median(ratios):.2f} | {min(ratios):.2f}-{max(ratios):.2f} |")


if __name__ == "__main__":
    main()
