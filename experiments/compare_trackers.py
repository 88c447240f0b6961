"""saltorch against the comparison trackers on a folder of annotated clips, all from the same start box.

    python experiments/compare_trackers.py [--clips DIR] --out DIR [--trackers saltorch,csrt,camshift,...]
                                           [--max-frames N] [--config YAML] [--workers W] [key=value ...]

:mod:`saltorch.evaluate` with the real clips (``../shared/data/tracking``) and saltorch, CSRT, KCF, mean-shift
and CamShift as defaults: per-clip boxes in ``<out>/<tracker>/``, ``summary.csv``, ``summary.md``,
``success.png``, ``precision.png``, resumable. Adds ``table.md``: mean AUC and precision per tracker, and each
tracker's mean AUC as a ratio of CSRT's.
"""

from __future__ import annotations

import sys

from saltorch.evaluate import build_parser, evaluate_from_args, report
from saltorch.evaluation.experiment import RESUMES, TRACKING_CLIPS, command
from saltorch.evaluation.results import tracker_means
from saltorch.outputs import write_text

TRACKERS = "saltorch,csrt,kcf,meanshift,camshift"


def ratio_table(rows) -> str:
    """Markdown: mean AUC and precision@20 per tracker and the mean AUC over CSRT's (when CSRT ran)."""
    means = tracker_means(rows)
    reference = means.get("csrt", {}).get("auc")
    lines = ["| tracker | mean AUC | mean precision@20 | AUC / CSRT's |", "|---|---|---|---|"]
    for name, m in means.items():
        if m["auc"] is None:
            lines.append(f"| {name} | | | |")
            continue
        ratio = f"{m['auc'] / reference:.2f}" if reference else ""
        lines.append(f"| {name} | {m['auc']:.3f} | {m['precision_20']:.3f} | {ratio} |")
    return "\n".join(lines) + "\n"


@command(RESUMES)
def main(argv: list[str] | None = None) -> int:
    parser = build_parser("python experiments/compare_trackers.py", clips=TRACKING_CLIPS, trackers=TRACKERS)
    args = parser.parse_intermixed_args(argv)
    rows = evaluate_from_args(args)
    write_text(args.out / "table.md", ratio_table(rows))
    return report(rows, args.out)


if __name__ == "__main__":
    sys.exit(main())
