"""How much of a clip's AUC range over runs its boxes' centres make, and how much their sizes.

    python experiments/range_parts.py --tracker target_aware --clips ../shared/data/tracking \
        --runs results/target_aware results/target_aware:ta_seed1 results/target_aware:ta_seed2

Each run is a ``saltorch.evaluate`` folder, ``RUN[:NAME]``: the tracks ``<RUN>/<NAME>/<clip>.txt`` (NAME:
``--tracker``), of the same clips, differing in the seed or the start (the runs `experiments/spread.py` reads
the summaries of). For every clip, the range over the runs of the success AUC of: each run's track (the whole
range, spread.py's); each run's box centres with the ``--reference`` run's sizes (the centres' part); the
reference's centres with each run's sizes (the sizes' part). A part near the whole is where the runs differ: a
tracker whose sizes move by a step with the seed has a sizes' part near its whole range. The parts do not add up
to the whole: each is the range of a track that differs from the reference's in one way only. The last rows are
the median and the maximum over clips. ``--out FILE`` also writes the table (markdown).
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


def recombined(centres_of: np.ndarray, sizes_of: np.ndarray) -> np.ndarray:
    """``(T, 4)`` boxes with the centres of ``centres_of`` and the sizes of ``sizes_of`` (both ``(T, 4)``, ``x,
    y, w, h``)."""
    centres = centres_of[:, :2] + centres_of[:, 2:] / 2
    return np.concatenate([centres - sizes_of[:, 2:] / 2, sizes_of[:, 2:]], axis=1)


def range_parts(tracks: list[np.ndarray], truth: np.ndarray, reference: int) -> tuple[float, float, float]:
    """The AUC ranges over ``tracks`` (each ``(T, 4)``) against ``truth``: whole, centres' part, sizes' part."""
    count = min(len(truth), *(len(track) for track in tracks))
    tracks = [track[:count] for track in tracks]
    truth_boxes = torch.from_numpy(truth[:count])

    def spread(boxes: list[np.ndarray]) -> float:
        aucs = [float(success_auc(torch.from_numpy(box), truth_boxes)) for box in boxes]
        return max(aucs) - min(aucs)

    base = tracks[reference]
    return (spread(tracks), spread([recombined(track, base) for track in tracks]),
            spread([recombined(base, track) for track in tracks]))


def parts_table(clips: Path, runs: list[tuple[Path, str]], reference: int) -> str:
    """The markdown table of every clip's whole range and its two parts, with the median and maximum rows."""
    first, name = runs[0]
    names = sorted(path.stem for path in (first / name).glob("*.txt") if not path.name.endswith(".error.txt"))
    lines = ["| clip | AUC range | centres' part | sizes' part |", "|---|---|---|---|"]
    rows = []
    for clip in names:
        paths = [run / tracker / f"{clip}.txt" for run, tracker in runs]
        truth_file = clips / clip / "groundtruth_rect.txt"
        if not all(path.is_file() for path in paths) or not truth_file.is_file():
            continue
        rows.append(range_parts([read_groundtruth(path) for path in paths], read_groundtruth(truth_file), reference))
        lines.append(f"| {clip} | " + " | ".join(f"{value:.3f}" for value in rows[-1]) + " |")
    if not rows:
        raise SaltorchError(f"no clip has a track in every run and a groundtruth_rect.txt in {clips}")
    for label, summary in (("median", statistics.median), ("maximum", max)):
        lines.append(f"| **{label}** | " + " | ".join(f"**{summary(column):.4f}**" for column in zip(*rows)) + " |")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--tracker", required=True, help="the tracker's name in a run given without :NAME")
    parser.add_argument("--clips", type=Path, required=True, help="the clips' folder (OTB: <clip>/groundtruth_rect.txt)")
    parser.add_argument("--runs", nargs="+", required=True, metavar="RUN[:NAME]",
                        help="saltorch.evaluate output folders (RUN:NAME: tracker NAME's tracks there)")
    parser.add_argument("--reference", type=int, default=0,
                        help="the run whose sizes (and centres) the parts are recombined with, by its place in "
                             "--runs from 0 (default 0)")
    parser.add_argument("--out", type=Path, help="also write the table here (markdown)")
    args = parser.parse_args(argv)
    runs = []
    for run in args.runs:
        folder, _, name = run.partition(":")
        runs.append((Path(folder), name or args.tracker))
    if len(runs) < 2:
        print(f"--runs: expected at least two runs to compare, got {len(runs)}", file=sys.stderr)
        return 2
    if not 0 <= args.reference < len(runs):
        print(f"--reference: expected a place in --runs from 0 to {len(runs) - 1}, got {args.reference}",
              file=sys.stderr)
        return 2
    for folder, name in runs:
        if not (folder / name).is_dir():
            print(f"--runs: {folder} has no tracks of {name} ({folder / name} is not a folder)", file=sys.stderr)
            return 2
    try:
        table = parts_table(args.clips, runs, args.reference)
    except SaltorchError as error:  # a track or ground truth that does not read names its file and line
        print(error, file=sys.stderr)
        return 2
    return print_table(table, args.out)


if __name__ == "__main__":
    sys.exit(main())
