"""How much a tracker's per-clip AUC moves with the particle filter's seed and with a sub-pixel start.

    python experiments/spread.py --tracker target_aware \
        --seeds results/seed0/summary.csv results/seed1/summary.csv results/seed2/summary.csv \
        --shifts results/shift_minus/summary.csv results/seed0/summary.csv results/shift_plus/summary.csv

Each group (``--seeds``, ``--shifts``) is a list of ``saltorch.evaluate`` runs of the same clips that differ
in one thing: the seed (``seed=1``), or the start box (``data.start_shift=[-0.5,-0.5]``: OTB's spatial
robustness check). For every clip scored in all runs of a group, the range of the tracker's success AUC over
the runs (max - min) is the clip's spread; the table gives each clip's AUCs and spread, and per group the
median and maximum spread and how many clips move by more than 0.10, and the median's 95 % interval over
clips (a percentile bootstrap: the clips drawn with replacement, 10,000 times, seed 0): how far the median
itself would move on other clips like these, against which a bound on it (0.02, say) is read. A difference
between two variants smaller than the typical spread is noise. ``--out FILE`` also writes the table
(markdown).

An entry ``SUMMARY:NAME`` takes the run of tracker ``NAME`` in that summary instead of ``--tracker``'s: seeds
run in one evaluation under names of their own (``saltorch.evaluate --trackers
target_aware,target_aware_seed1=target_aware@seed=1,target_aware_seed2=target_aware@seed=2``) are
``--seeds R/summary.csv R/summary.csv:target_aware_seed1 R/summary.csv:target_aware_seed2``.
"""

from __future__ import annotations

import argparse
import statistics
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from select_by_halves import read_scores  # noqa: E402

from saltorch.evaluation.experiment import print_table  # noqa: E402

LARGE = 0.10  # a spread that changes the outcome of a clip
BOOTSTRAP_DRAWS = 10_000


def summary_and_tracker(entry: str, tracker: str) -> tuple[str, str]:
    """``(summary path, tracker name)`` of a group's entry: ``SUMMARY:NAME``, or ``SUMMARY`` for ``tracker``
    (a path that is a file as it stands is never split, so a colon in a file's name is read as part of it)."""
    path, colon, name = entry.rpartition(":")
    if not colon or not path or not name or Path(entry).is_file():
        return entry, tracker
    return path, name


def clip_spreads(runs: list[dict[str, float]]) -> dict[str, tuple[list[float], float]]:
    """``{clip: (AUC of each run, max - min)}`` over the clips every run scored."""
    clips = sorted(set.intersection(*(set(run) for run in runs))) if runs else []
    return {clip: ([run[clip] for run in runs], max(run[clip] for run in runs) - min(run[clip] for run in runs))
            for clip in clips}


def median_interval(ranges: list[float], draws: int = BOOTSTRAP_DRAWS, seed: int = 0) -> tuple[float, float]:
    """The 95 % percentile-bootstrap interval of the median of ``ranges``: the medians of ``draws`` samples of
    as many clips drawn with replacement, their 2.5th and 97.5th percentiles."""
    values = np.asarray(ranges, dtype=float)
    drawn = np.random.default_rng(seed).integers(0, len(values), size=(draws, len(values)))
    low, high = np.percentile(np.median(values[drawn], axis=1), [2.5, 97.5])
    return float(low), float(high)


def summary(spreads: dict[str, tuple[list[float], float]]) -> dict[str, float]:
    """Median and maximum spread over clips, the median's :func:`median_interval`, and the number of clips
    whose spread exceeds :data:`LARGE`."""
    ranges = [spread for _, spread in spreads.values()]
    return {"median": statistics.median(ranges), "median_interval": median_interval(ranges), "max": max(ranges),
            "large": sum(r > LARGE for r in ranges), "clips": len(ranges)}


def spread_table(groups: dict[str, dict[str, tuple[list[float], float]]]) -> str:
    """The markdown table of every group's per-clip AUCs and spreads, and their summaries."""
    names = list(groups)
    clips = sorted(set().union(*(set(g) for g in groups.values())))
    header = "| clip | " + " | ".join(f"{name}: AUC of each run | {name}: range" for name in names) + " |"
    lines = [header, "|---" * (1 + 2 * len(names)) + "|"]
    for clip in clips:
        cells = []
        for name in names:
            if clip in groups[name]:
                values, spread = groups[name][clip]
                cells += [" / ".join(f"{v:.3f}" for v in values), f"{spread:.3f}"]
            else:
                cells += ["", ""]
        lines.append(f"| {clip} | " + " | ".join(cells) + " |")
    figures = {name: summary(groups[name]) for name in names}
    lines.append("| **median range** | " + " | ".join(f" | **{figures[n]['median']:.3f}**" for n in names) + " |")
    lines.append("| median range, 95 % interval over clips | "
                 + " | ".join(" | {:.3f} to {:.3f}".format(*figures[n]["median_interval"]) for n in names) + " |")
    lines.append("| **maximum range** | " + " | ".join(f" | **{figures[n]['max']:.3f}**" for n in names) + " |")
    lines.append(f"| clips with a range > {LARGE:.2f} | "
                 + " | ".join(f" | {figures[n]['large']} of {figures[n]['clips']}" for n in names) + " |")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--tracker", required=True, help="the tracker's name in the summaries")
    parser.add_argument("--seeds", nargs="+", default=[], metavar="SUMMARY[:NAME]",
                        help="runs that differ in the seed (SUMMARY:NAME: tracker NAME's run in SUMMARY)")
    parser.add_argument("--shifts", nargs="+", default=[], metavar="SUMMARY[:NAME]",
                        help="runs that differ in data.start_shift")
    parser.add_argument("--out", type=Path, default=None, help="also write the table here (markdown)")
    args = parser.parse_args(argv)
    groups = {}
    for name, paths in (("seeds", args.seeds), ("shifts", args.shifts)):
        if not paths:
            continue
        if len(paths) < 2:
            print(f"--{name}: got 1 summary, allowed: 2 or more (a spread is over runs)", file=sys.stderr)
            return 2
        runs = []
        for entry in paths:
            path, tracker = summary_and_tracker(entry, args.tracker)
            if not Path(path).is_file():
                print(f"--{name}: {path}: no such file", file=sys.stderr)
                return 2
            scores = read_scores(path)
            if tracker not in scores:
                option = "--tracker" if tracker == args.tracker and path == entry else f"--{name}"
                print(f"{option}: {tracker} not in {path} (it has {', '.join(sorted(scores))})", file=sys.stderr)
                return 2
            runs.append(scores[tracker])
        spreads = clip_spreads(runs)
        if not spreads:
            print(f"--{name}: no clip is scored in every one of {', '.join(paths)}", file=sys.stderr)
            return 2
        groups[name] = spreads
    if not groups:
        print("--seeds, --shifts: give at least one group of summaries", file=sys.stderr)
        return 2
    table = spread_table(groups)
    return print_table(table, args.out)


if __name__ == "__main__":
    sys.exit(main())
