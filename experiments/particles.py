"""Particles against accuracy and speed: saltorch's mean success AUC and milliseconds per frame against N.

    python experiments/particles.py [--clips DIR] --out DIR [--max-frames N] [--particles 10,30,...,10000]
                                    [--workers W] [--config YAML] [--quiet] [key.sub=value ...]

saltorch (the defaults, or ``--config``) with ``tracker.particles`` set to each count on the real clips
(default ../shared/data/tracking, their first N frames), from each clip's first ground-truth box. The paper
uses 100 particles. Speed is the runner's per-frame time (saliency maps included; one torch thread per
worker process), as the median over the clips of each clip's mean milliseconds per frame; it is measured
while the other worker runs, so compare counts with each other, not with benchmarks/.

Out: ``<out>/particles_<count>/`` the evaluation runner's results per count (resumable: a rerun tracks only
what is missing), ``table.csv`` (``particles,auc,precision_20,ms_per_frame,clips_scored,clips``),
``table.md`` and ``figure.png`` (mean AUC and ms per frame against the count, log x).
Exit 0, 1 when a job failed (named; its clip left out), 2 for bad input, 130 interrupted.
"""

from __future__ import annotations

import dataclasses
import csv
import io
import statistics
import sys
from pathlib import Path

from saltorch.errors import SaltorchError
from saltorch.evaluation.experiment import (
    command,
    experiment_parser,
    markdown_table,
    publish_experiment,
    scored_note,
    write_figure,
)
from saltorch.evaluation.jobs import find_clips, plan_jobs
from saltorch.evaluation.runner import run_job_groups
from saltorch.evaluation.viz import plt
from saltorch.tracking.registry import SALTORCH

PARTICLES = "10,30,100,300,1000,3000,10000"


def parse_counts(text: str) -> list[int]:
    """``"10,30,100"`` -> ``[10, 30, 100]``: distinct integers >= 1, sorted."""
    counts = []
    for item in (part.strip() for part in text.split(",")):
        if not item.isdigit() or int(item) < 1:
            raise SaltorchError(f"--particles: got {item!r}, allowed: comma-separated integers >= 1, e.g. {PARTICLES}")
        counts.append(int(item))
    if len(set(counts)) != len(counts):
        raise SaltorchError(f"--particles: got {text!r}, a count is given twice")
    return sorted(counts)


def count_table(counts: list[int], rows_by_count: dict[int, list]) -> list[dict]:
    """Per count: mean AUC and precision@20 over the clips scored, median ms per frame over the clips timed."""
    table = []
    for count in counts:
        rows = rows_by_count[count]
        scored = [row for row in rows if row.scored]
        millis = [1000.0 / row.fps for row in rows if row.fps]
        table.append({
            "particles": count, "clips": len(rows), "clips_scored": len(scored),
            "auc": sum(r.auc for r in scored) / len(scored) if scored else None,
            "precision_20": sum(r.precision_20 for r in scored) / len(scored) if scored else None,
            "ms_per_frame": statistics.median(millis) if millis else None,
        })
    return table


def _number(value: float | None, digits: int) -> str:
    return "" if value is None else f"{value:.{digits}f}"


def table_csv(table: list[dict]) -> str:
    stream = io.StringIO()
    writer = csv.writer(stream, lineterminator="\n")
    writer.writerow(["particles", "auc", "precision_20", "ms_per_frame", "clips_scored", "clips"])
    for e in table:
        writer.writerow([e["particles"], _number(e["auc"], 6), _number(e["precision_20"], 6),
                         _number(e["ms_per_frame"], 3), e["clips_scored"], e["clips"]])
    return stream.getvalue()


def table_markdown(table: list[dict], max_frames: int | None) -> str:
    clips = max((e["clips"] for e in table), default=0)
    cut = f", first {max_frames} frames" if max_frames else ""
    lines = [f"saltorch with N particles on {clips} clips{cut}, from the first ground-truth box; ms per frame: the "
             "median over clips of the mean per frame (one torch thread per worker).", ""]
    lines += markdown_table(["particles", "mean AUC", "mean precision@20", "ms per frame"], (
        [f"{e['particles']}{scored_note(e)}", _number(e["auc"], 3), _number(e["precision_20"], 3),
         _number(e["ms_per_frame"], 1)] for e in table))
    return "\n".join(lines) + "\n"


def plot(path: Path, table: list[dict]) -> None:
    figure, (accuracy, speed) = plt.subplots(1, 2, figsize=(8.8, 3.4))
    done = [e for e in table if e["auc"] is not None]
    accuracy.plot([e["particles"] for e in done], [e["auc"] for e in done], marker="o", color="C0")
    # from 0: a zoomed axis would make differences of a few thousandths look like a trend
    top = min(1.0, 1.5 * max((e["auc"] for e in done), default=0.67))
    accuracy.set(ylabel="mean success AUC", title="accuracy", ylim=(0, top))
    timed = [e for e in table if e["ms_per_frame"] is not None]
    speed.plot([e["particles"] for e in timed], [e["ms_per_frame"] for e in timed], marker="o", color="C3")
    speed.set(ylabel="ms per frame (median over clips)", title="speed")
    for axis in (accuracy, speed):
        axis.set_xscale("log")
        axis.set_xlabel("particles")
        axis.axvline(100, color="grey", ls="--", lw=0.8)  # the paper's count
        axis.grid(alpha=0.3)
    speed.set_ylim(bottom=0)
    write_figure(figure, path)


def build_parser():
    parser = experiment_parser("python experiments/particles.py", __doc__.splitlines()[0], max_frames=100,
                               overrides="config overrides")
    parser.add_argument("--particles", default=PARTICLES, help="particle counts")
    return parser


@command()
def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_intermixed_args(argv)
    counts = parse_counts(args.particles)
    folders = find_clips(args.clips)
    # the count last: it wins over a tracker.particles in the overrides
    plans = {count: plan_jobs(folders, [SALTORCH], args.out / f"particles_{count}", args.config,
                              [*args.overrides, f"tracker.particles={count}"], args.max_frames) for count in counts}
    # every count's jobs in one pool, clip-major
    rows_by_count = run_job_groups(plans, args.workers, progress=not args.quiet, interleave=True,
                                   summaries={count: args.out / f"particles_{count}" for count in counts}, plots=False)
    # every job's tracker is saltorch: name the count in the notes and the error line instead
    rows = [dataclasses.replace(rows_by_count[count][index], tracker=f"particles_{count}")
            for index in range(len(folders)) for count in counts]
    table = count_table(counts, rows_by_count)
    markdown = table_markdown(table, args.max_frames)
    return publish_experiment(args.out, table_csv(table), markdown, lambda path: plot(path, table), rows)


if __name__ == "__main__":
    sys.exit(main())
