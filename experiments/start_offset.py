"""How much of a sub-pixel start a tracker keeps: the box's offset from the true centre, run by run.

    python experiments/start_offset.py --tracker target_aware --clips ../shared/data/tracking \
        --runs results/shift-0.5 results/target_aware results/shift0.5 --shifts -0.5 0 0.5

Each run is a ``saltorch.evaluate`` folder of the same clips whose start boxes differ by ``--shifts`` px (x
and y together, ``data.start_shift``); its tracks are ``<run>/<tracker>/<clip>.txt``. For every clip, the
median over the frames of the box centre's offset from the true centre (x and y, original pixels) in each
run, and the kept share: the least-squares slope of the offset against the start's shift, the mean of x's
and y's. A tracker that forgets where it started keeps 0; one whose box holds the start's offset to the
object for the whole clip keeps 1, and then a start half a pixel off moves its IoU with the truth, and its
AUC, on every frame (most on a small box), whatever else happens. How much is the last column, the AUC
range of the offset alone: the track of the run started closest to the true box, moved by each run's shift
relative to it (x and y), scored against the truth: the range over the starts of a tracker that kept all of
the offset and nothing else changed. The last row is the median over clips (a clip lost in some run has a
meaningless slope: the median is what it does not move). ``--out FILE`` also writes the table (markdown).
"""

from __future__ import annotations

import argparse
import statistics
import sys
from pathlib import Path

import numpy as np
import torch

from saltorch.data.groundtruth import read_groundtruth
from saltorch.errors import SaltorchError
from saltorch.evaluation.experiment import print_table
from saltorch.evaluation.metrics import success_auc


def median_offset(track: np.ndarray, truth: np.ndarray) -> np.ndarray:
    """``(2,)`` the median over the frames both have of the box centre minus the true centre (x, y)."""
    count = min(len(track), len(truth))
    track, truth = track[:count], truth[:count]
    present = np.isfinite(truth).all(axis=1) & np.isfinite(track).all(axis=1)
    if not present.any():
        return np.full(2, np.nan)
    offset = (track[present, :2] + track[present, 2:] / 2) - (truth[present, :2] + truth[present, 2:] / 2)
    return np.median(offset, axis=0)


def kept_share(shifts: list[float], offsets: np.ndarray) -> float:
    """The least-squares slope of ``offsets`` ``(R, 2)`` against ``shifts`` ``(R,)``, the mean of x's and y's."""
    x = np.asarray(shifts, dtype=np.float64) - np.mean(shifts)
    slopes = (x[:, None] * (offsets - offsets.mean(axis=0))).sum(axis=0) / (x**2).sum()
    return float(slopes.mean())


def offset_alone_range(track: np.ndarray, truth: np.ndarray, moves: list[float]) -> float:
    """The range of the success AUC of ``track`` moved by each of ``moves`` px (x and y together)."""
    count = min(len(track), len(truth))
    truth_boxes = torch.from_numpy(truth[:count])
    aucs = []
    for move in moves:
        moved = torch.from_numpy(track[:count].copy())
        moved[:, :2] += move
        aucs.append(float(success_auc(moved, truth_boxes)))
    return max(aucs) - min(aucs)


def offsets_table(tracker: str, clips: Path, runs: list[Path], shifts: list[float]) -> str:
    """The markdown table of every clip's median offsets in each run and its kept share, with their summary."""
    names = sorted(path.stem for path in (runs[0] / tracker).glob("*.txt") if not path.name.endswith(".error.txt"))
    header = ["clip"] + [f"offset x, y from {shift:+g} px" for shift in shifts] + ["kept", "AUC range of the offset alone"]
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    reference = min(range(len(shifts)), key=lambda index: abs(shifts[index]))
    kept, alone = [], []
    for name in names:
        tracks = [run / tracker / f"{name}.txt" for run in runs]
        truth_file = clips / name / "groundtruth_rect.txt"
        if not all(path.is_file() for path in tracks) or not truth_file.is_file():
            continue
        truth = read_groundtruth(truth_file)
        boxes = [read_groundtruth(path) for path in tracks]
        offsets = np.stack([median_offset(track, truth) for track in boxes])
        if not np.isfinite(offsets).all():
            continue
        kept.append(kept_share(shifts, offsets))
        alone.append(offset_alone_range(boxes[reference], truth, [shift - shifts[reference] for shift in shifts]))
        cells = [f"{x:+.2f}, {y:+.2f}" for x, y in offsets]
        lines.append(f"| {name} | " + " | ".join(cells) + f" | {kept[-1]:.2f} | {alone[-1]:.3f} |")
    if not kept:
        raise SaltorchError(f"no clip has a track of {tracker} in every run and a groundtruth_rect.txt in {clips}")
    blank = " |" * len(shifts)
    lines.append(f"| **median** |{blank} **{statistics.median(kept):.2f}** | **{statistics.median(alone):.3f}** |")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--tracker", required=True, help="the tracker's name in the runs")
    parser.add_argument("--clips", type=Path, required=True, help="the clips' folder (OTB: <clip>/groundtruth_rect.txt)")
    parser.add_argument("--runs", type=Path, nargs="+", required=True, help="saltorch.evaluate output folders")
    parser.add_argument("--shifts", type=float, nargs="+", required=True, help="each run's start shift, px")
    parser.add_argument("--out", type=Path, help="also write the table here (markdown)")
    args = parser.parse_args(argv)
    if len(args.runs) != len(args.shifts) or len(set(args.shifts)) < 2:
        print(f"--shifts: expected one shift per run, at least two of them different ({len(args.runs)} runs, "
              f"shifts {' '.join(f'{shift:g}' for shift in args.shifts)})", file=sys.stderr)
        return 2
    for run in args.runs:
        if not (run / args.tracker).is_dir():
            print(f"--runs: {run} has no tracks of {args.tracker} ({run / args.tracker} is not a folder)",
                  file=sys.stderr)
            return 2
    try:
        table = offsets_table(args.tracker, args.clips, args.runs, args.shifts)
    except SaltorchError as error:  # a track or ground truth that does not read names its file and line
        print(error, file=sys.stderr)
        return 2
    return print_table(table, args.out)


if __name__ == "__main__":
    sys.exit(main())
