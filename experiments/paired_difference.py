"""Paired difference of two trackers' success AUC over clips, with a bootstrap interval, from evaluations.

    python experiments/paired_difference.py results/run/summary.csv results/seed1/summary.csv \
        results/seed2/summary.csv --tracker target_aware --against csrt,target_aware_hog

Several ``summary.csv`` may hold the same tracker (runs with other seeds of the particle filter): a tracker's
score on a clip is then its mean over the runs that scored it there, and its mean over clips is printed for
each run. Names joined by ``+`` pool runs held in one summary under names of their own (``--tracker
target_aware+target_aware_seed1+target_aware_seed2``, from ``saltorch.evaluate --trackers
target_aware_seed1=target_aware@seed=1,...``). The comparison is over the clips both trackers scored: the mean
of the per-clip differences, its 95 % percentile bootstrap interval over clips
(:func:`saltorch.evaluation.crossval.bootstrap_interval`; the clips, not the frames, are the unit that varies)
and on how many clips the tracker is ahead.
"""

from __future__ import annotations

import argparse
import statistics
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from select_by_halves import POOL, mean_over_runs, missing_names, read_scores  # noqa: E402

from saltorch.evaluation.crossval import bootstrap_interval  # noqa: E402


def paired_difference(tracker: dict[str, float], against: dict[str, float]) -> dict:
    """The per-clip comparison of two ``{clip: auc}``: the clips both scored, the mean difference, its
    bootstrap interval and the number of clips where ``tracker`` is ahead."""
    clips = sorted(set(tracker) & set(against))
    if not clips:
        raise ValueError("the two trackers share no scored clip")
    differences = [tracker[clip] - against[clip] for clip in clips]
    return {"clips": len(clips), "tracker": statistics.mean(tracker[c] for c in clips),
            "against": statistics.mean(against[c] for c in clips), "difference": statistics.mean(differences),
            "interval": bootstrap_interval(differences), "ahead": sum(d > 0 for d in differences)}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("summaries", nargs="+", help="summary.csv of saltorch.evaluate runs")
    parser.add_argument("--tracker", required=True, help="a tracker name of the summaries (a+b: a's and b's runs)")
    parser.add_argument("--against", required=True, help="comma-separated tracker names to compare it with")
    args = parser.parse_args(argv)
    runs = []
    for path in args.summaries:
        if not Path(path).is_file():
            print(f"{path}: no such file", file=sys.stderr)
            return 2
        runs.append(read_scores(path))
    names = [args.tracker] + args.against.split(",")
    missing = missing_names(runs, names)
    if missing:
        print(f"--tracker/--against: {', '.join(missing)} in none of the summaries", file=sys.stderr)
        return 2
    for path, run in zip(args.summaries, runs):
        for name in args.tracker.split(POOL):
            if name in run:
                scores = run[name]
                print(f"{name} in {path}: mean AUC {statistics.mean(scores.values()):.3f} over {len(scores)} clips")
    tracker = mean_over_runs(runs, args.tracker)
    for name in names[1:]:
        result = paired_difference(tracker, mean_over_runs(runs, name))
        low, high = result["interval"]
        print(f"{args.tracker} - {name} over the {result['clips']} clips both scored: {result['tracker']:.3f} - "
              f"{result['against']:.3f} = {result['difference']:+.3f} (95 % bootstrap {low:+.3f} to {high:+.3f}); "
              f"ahead on {result['ahead']} of {result['clips']}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
