"""Two-fold cross-validated choice among tracker variants, from an evaluation's per-clip scores.

    python experiments/select_by_halves.py RESULTS/summary.csv [SEED1/summary.csv ...] \
        --variants target_aware,target_aware_no_scale,...

The clips (sorted by name) are split into two halves, alternately. For each half, the variant with the best
mean success AUC on the *other* half is chosen and scored on this half; the reported figure is the mean over
all clips of what the chosen variants scored on the half they were not chosen on. It is the honest figure for
"pick the best variant on these clips": a variant's score on the clips it was picked on is not reported.
With several summaries (runs with other seeds of the particle filter), a variant's score on a clip is its
mean over the runs that scored it there. Seeds run in one evaluation under names of their own
(``--trackers target_aware_seed1=target_aware@seed=1``) are pooled the same way by joining the names with
``+`` (``--variants target_aware+target_aware_seed1+target_aware_seed2,...``).
"""

from __future__ import annotations

import argparse
import csv
import os
import statistics
import sys
from collections import defaultdict


def read_scores(path: str) -> dict[str, dict[str, float]]:
    """``{tracker: {clip: auc}}`` of an evaluation's ``summary.csv`` (rows without a score left out)."""
    scores: dict[str, dict[str, float]] = defaultdict(dict)
    with open(path, newline="") as handle:
        for row in csv.DictReader(handle):
            if row["auc"]:
                scores[row["tracker"]][row["clip"]] = float(row["auc"])
    return scores


POOL = "+"  # joins the names of one tracker's runs held in one summary (its seeds under names of their own)


def mean_over_runs(runs: list[dict[str, dict[str, float]]], tracker: str) -> dict[str, float]:
    """``{clip: mean AUC over the runs that scored the tracker on it}``; ``tracker`` may be names joined by
    :data:`POOL`, each name's scores in each run counting as a run of it."""
    clips: dict[str, list[float]] = {}
    for run in runs:
        for name in tracker.split(POOL):
            for clip, auc in run.get(name, {}).items():
                clips.setdefault(clip, []).append(auc)
    return {clip: statistics.mean(values) for clip, values in clips.items()}


def missing_names(runs: list[dict[str, dict[str, float]]], trackers: list[str]) -> list[str]:
    """The names in ``trackers`` (pooled ones split at :data:`POOL`) that no run scored."""
    names = [name for tracker in trackers for name in tracker.split(POOL)]
    return [name for name in names if not any(name in run for run in runs)]


def select_by_halves(scores: dict[str, dict[str, float]], variants: list[str]) -> tuple[float, list[tuple[str, str]]]:
    """The cross-validated mean AUC and, per half, ``(chosen variant, the half's clips joined)``."""
    clips = sorted(set.intersection(*(set(scores[v]) for v in variants)))
    halves = [clips[0::2], clips[1::2]]
    reported: list[float] = []
    chosen = []
    for held_out, train in ((halves[0], halves[1]), (halves[1], halves[0])):
        best = max(variants, key=lambda v: statistics.mean(scores[v][c] for c in train))
        reported += [scores[best][c] for c in held_out]
        chosen.append((best, ",".join(held_out)))
    return statistics.mean(reported), chosen


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("summaries", nargs="+", help="summary.csv of saltorch.evaluate runs (several: seeds)")
    parser.add_argument("--variants", required=True,
                        help="comma-separated tracker names of summary.csv (a+b: the runs of a and b pooled)")
    args = parser.parse_args(argv)
    runs = []
    for path in args.summaries:
        if not os.path.isfile(path):
            print(f"{path}: no such file", file=sys.stderr)
            return 2
        runs.append(read_scores(path))
    variants = args.variants.split(",")
    missing = missing_names(runs, variants)
    if missing:
        known = sorted(set().union(*runs))
        print(f"--variants: {', '.join(missing)} not in {', '.join(args.summaries)} (they have {', '.join(known)})",
              file=sys.stderr)
        return 2
    scores = {variant: mean_over_runs(runs, variant) for variant in variants}
    mean, chosen = select_by_halves(scores, variants)
    for index, (variant, clips) in enumerate(chosen):
        print(f"half {index + 1} ({clips}): chosen on the other half: {variant}")
    print(f"cross-validated mean AUC: {mean:.3f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
