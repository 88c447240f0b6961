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
from pathlib import Path

from saltorch.evaluate import build_parser, run_from_args, tracker_means
from saltorch.outputs import write_text

TRACKING = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "tracking"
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


def main(argv: list[str] | None = None) -> int:
    parser = build_parser("python experiments/compare_trackers.py", clips=TRACKING, trackers=TRACKERS)
    args = parser.parse_intermixed_args(argv)
    code, rows = run_from_args(args)
    if rows:
        write_text(args.out / "table.md", ratio_table(rows))
    return code


if __name__ == "__main__":
    sys.exit(main())
