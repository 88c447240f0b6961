"""How a tracker's frames split by phase, and whether its box is on the target in each: where it believes
the target lost while its box is still on it, and followed while the box is off it.

    python experiments/phases.py [--clips ../shared/data/tracking] [--names Couple,David] [--config target_aware] \
        [--workers 2] [--out FILE] [key=value ...]

saltorch (``--config`` with the ``key=value`` overrides and ``tracker.init=groundtruth``) tracks each clip whole
from its first true box. Per clip, of the frames with a true box: how many were in each phase
(:data:`~saltorch.tracking.attention.PHASES`: establishing, following, shifting, searching: the target lost and
looked for), how many the tracker searched with its box on the target (IoU > 0.5: it believed the target lost,
learning nothing, though it was not) and how many it followed with its box off it (IoU < 0.1: a drift it did not
notice). The last row sums over the clips. Each clip is printed as it finishes (``--workers`` processes,
spawned, one torch thread each; with one, in this process); the table is written whole at the end. Exit 0; 2 for
bad input (one line naming it); 130 interrupted (nothing written).
"""

from __future__ import annotations

import argparse
import multiprocessing
import sys
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path

import numpy as np
import torch

from saltorch.config import load_config
from saltorch.data import open_clip
from saltorch.errors import SaltorchError
from saltorch.evaluation.experiment import TRACKING_CLIPS, add_arguments, at_least, clip_names, command, print_table
from saltorch.evaluation.metrics import iou
from saltorch.evaluation.runner import stop_pool
from saltorch.tracking.attention import PHASES, SEARCHING
from saltorch.tracking.registry import build_tracker, run_tracker

ON_TARGET, OFF_TARGET = 0.5, 0.1  # IoU above which the box is on the target, below which it is off it


def phase_counts(phases: list[str], overlaps: np.ndarray) -> dict[str, int]:
    """Of the frames with a finite ``overlaps`` (IoU with the truth): the count in each of :data:`PHASES`,
    ``searching_on`` (searching, IoU > 0.5), ``following_off`` (any other phase after the first frame, IoU < 0.1)
    and ``scored``."""
    phases = np.asarray(phases)
    scored = np.isfinite(overlaps)
    counts = {phase: int((scored & (phases == phase)).sum()) for phase in PHASES}
    searching = scored & (phases == SEARCHING)
    counts["searching_on"] = int((searching & (overlaps > ON_TARGET)).sum())
    tracked = scored & ~searching
    tracked[:1] = False  # the start box is the truth
    counts["following_off"] = int((tracked & (overlaps < OFF_TARGET)).sum())
    counts["scored"] = int(scored.sum())
    return counts


COLUMNS = ("scored", *PHASES, "searching_on", "following_off")
HEADER = ("clip", "frames with a true box", *PHASES, "searching, box on the target (IoU > 0.5)",
          "not searching, box off the target (IoU < 0.1)")


def track_clip(folder: Path, config: str, overrides: list[str]) -> dict[str, int]:
    """:func:`phase_counts` of saltorch's whole track of the clip in ``folder``, the process at one torch
    thread as the evaluation's workers are (the tracker then takes its config's ``threads``)."""
    torch.set_num_threads(1)
    settings = load_config(config, ["tracker.init=groundtruth", *overrides])
    clip = open_clip(folder, max_side=settings.data.max_side)
    if clip.groundtruth is None or not torch.isfinite(clip.groundtruth[0]).all():
        raise SaltorchError(f"{folder}: no true box on its first frame to start from")
    result = run_tracker(build_tracker("saltorch", settings), clip, clip.groundtruth[0])
    overlaps = iou(result.boxes.double(), clip.groundtruth.double()).numpy()
    return phase_counts(list(result.phases), overlaps)


def _tracked(clips: Path, names: list[str], config: str, overrides: list[str], workers: int):
    """``(name, counts)`` of each clip as it finishes: in this process with one worker, else in ``workers``
    spawned processes (as the evaluation runner does: a fork would copy this process's threads and handlers),
    stopped when this one is."""
    if workers == 1:
        for name in names:
            yield name, track_clip(clips / name, config, overrides)
        return
    executor = ProcessPoolExecutor(workers, mp_context=multiprocessing.get_context("spawn"))
    try:
        futures = {executor.submit(track_clip, clips / name, config, overrides): name for name in names}
        for future in as_completed(futures):
            yield futures[future], future.result()
    except BaseException:
        stop_pool(executor)
        raise
    executor.shutdown(wait=True)


def phases_table(clips: Path, names: list[str], config: str, overrides: list[str], workers: int) -> str:
    """The markdown table: a row of :data:`COLUMNS` per clip of ``names``, in that order, then their sums."""
    load_config(config, ["tracker.init=groundtruth", *overrides])  # a bad config is named before any clip runs
    rows = {}
    for name, counts in _tracked(clips, names, config, overrides, workers):
        rows[name] = counts
        print(f"{name}: " + ", ".join(f"{key} {counts[key]}" for key in COLUMNS), file=sys.stderr, flush=True)
    lines = ["| " + " | ".join(HEADER) + " |", "|" + "---|" * len(HEADER)]
    lines += [f"| {name} | " + " | ".join(str(rows[name][key]) for key in COLUMNS) + " |" for name in names]
    totals = [sum(row[key] for row in rows.values()) for key in COLUMNS]
    lines.append("| **all clips** | " + " | ".join(f"**{total}**" for total in totals) + " |")
    return "\n".join(lines) + "\n"


@command("nothing was written")
def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0],
                                     formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    add_arguments(parser, clips=TRACKING_CLIPS, workers=2, overrides="overrides of the config")
    parser.add_argument("--config", default="target_aware", help="a config name or YAML path")
    parser.add_argument("--names", help="comma-separated clip names (default: every clip with a groundtruth_rect.txt)")
    parser.add_argument("--out", type=Path, help="also write the table here (markdown)")
    args = parser.parse_args(argv)
    at_least(args.workers, 1, "--workers")
    names = clip_names(args.clips, args.names)
    return print_table(phases_table(args.clips, names, args.config, args.overrides, args.workers), args.out)


if __name__ == "__main__":
    sys.exit(main())
