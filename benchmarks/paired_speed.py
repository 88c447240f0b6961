"""Paired whole-run speed of two saltorch configs: what a change that moves no box, or only float rounding, buys.

    python benchmarks/paired_speed.py A B [--rounds 12]

``A`` and ``B`` are configs as the command line takes them (a name, a YAML path), each optionally followed by
``@key=value`` overrides (``target_aware@template.transform=fft``). Whole runs (``run_tracker``, the frames
read and tracked) of both, from the true first box, on the speed clips of ``benchmarks/tracker_speed.py`` (the
synthetic clip, 120 frames of David and of tlp_CarChase2, each at the config's ``data.max_side``), in one
process, pair after pair: A then B in odd rounds, B then A in even ones, so that the machine's drift over
seconds (about 2x on a shared 2-core machine) reaches both alike and the order does not favour either. Prints
each clip's median fps of both and the median over the pairs of A's time over B's, with its quartiles: a
ratio above 1 is B faster. Whole-run medians of unpaired rounds (``tracker_speed.py``) vary by 5 to 15 %
from run to run here, more than the changes this measures. Run it on a quiet machine.
"""

from __future__ import annotations

import argparse
import platform
import statistics
import time

import torch

from saltorch.config import load_config
from saltorch.data import Clip, SyntheticClip, open_clip
from saltorch.errors import SaltorchError
from saltorch.evaluation.experiment import TRACKING_CLIPS, available_cores
from saltorch.tracking.registry import build_tracker, run_tracker

CLIPS = {"synthetic": None, "David": TRACKING_CLIPS / "David", "tlp_CarChase2": TRACKING_CLIPS / "tlp_CarChase2"}
FRAMES = 120


def config_of(spelled: str):
    """``name[@key=value...]`` -> the loaded config, from the true first box."""
    name, *overrides = spelled.split("@")
    return load_config(name, [*overrides, "tracker.init=groundtruth"])


def clip_at(name: str, max_side: int) -> Clip | None:
    if CLIPS[name] is None:
        return SyntheticClip("moving_object", seed=0, frames=FRAMES)
    if not CLIPS[name].is_dir():
        return None
    return open_clip(str(CLIPS[name]), max_side=max_side).slice(0, FRAMES)


def run_seconds(config, clip: Clip) -> float:
    tracker = build_tracker("saltorch", config)
    started = time.perf_counter()
    run_tracker(tracker, clip, clip.groundtruth[0])
    return time.perf_counter() - started


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("a", help="config A, name or path, with @key=value overrides")
    parser.add_argument("b", help="config B")
    parser.add_argument("--rounds", type=int, default=12, help="pairs of runs on each clip")
    options = parser.parse_args()
    if options.rounds < 2:
        parser.error(f"--rounds: expected at least 2 (the order alternates), got {options.rounds}")
    try:
        configs = {"A": config_of(options.a), "B": config_of(options.b)}
    except SaltorchError as error:
        parser.error(str(error))
    print(f"# {platform.processor() or platform.machine()}, {available_cores()} cores, torch {torch.__version__}, "
          f"{options.rounds} pairs a clip")
    print(f"# A: {options.a}\n# B: {options.b}\n")
    print("| clip | frames | A fps | B fps | A's time / B's (pairs' median) | quartiles |\n|---|---|---|---|---|---|")
    for name in CLIPS:
        clips = {key: clip_at(name, config.data.max_side) for key, config in configs.items()}
        if any(clip is None for clip in clips.values()):
            print(f"| {name} | not there (../shared/data) | | | | |")
            continue
        for key, config in configs.items():
            run_tracker(build_tracker("saltorch", config), clips[key].slice(0, 3), clips[key].groundtruth[0])
        seconds = {"A": [], "B": []}
        for pair in range(options.rounds):
            for key in ("A", "B") if pair % 2 == 0 else ("B", "A"):
                seconds[key].append(run_seconds(configs[key], clips[key]))
        ratios = [a / b for a, b in zip(seconds["A"], seconds["B"])]
        low, _, high = statistics.quantiles(ratios, n=4)
        frames = len(clips["A"])
        print(f"| {name} | {frames} | {frames / statistics.median(seconds['A']):.1f} | "
              f"{frames / statistics.median(seconds['B']):.1f} | {statistics.median(ratios):.3f} | "
              f"{low:.3f}-{high:.3f} |", flush=True)


if __name__ == "__main__":
    main()
