"""The paper's Fig. 6: tracking through shape and scale change, saltorch against mean-shift, CamShift and KCF.

    python experiments/shape_change.py [--clips DIR] --out DIR [--max-frames N] [--seeds S] [--synthetic-frames T]
                                       [--workers W] [--trackers saltorch,meanshift,camshift,kcf] [--config YAML]
                                       [--quiet] [key.sub=value ...]

Two sets: synthetic ``shape_scale_change`` clips (seeds 0 .. S-1, T frames: the object's scale sweeps
1 -> 1.6 -> 0.6 -> 1 while it goes from an ellipse to an elongated box) and the real clips (default
../shared/data/tracking, their first N frames). Every tracker starts from the first ground-truth box. Besides
the success AUC, each tracked frame (the first, the start box, left out) is put in a bin by the ground-truth
box's area over the first frame's (< 0.5, 0.5-0.8, 0.8-1.25, 1.25-2, > 2; a bin holds ratios from its lower
edge up to, not including, its upper edge) and the mean IoU per bin is reported: a tracker whose box does not
follow the scale loses IoU in the outer bins.

Out: ``<out>/clips/`` the synthetic clips (lossless PNG, written once, reused), ``<out>/runs/synthetic`` and
``<out>/runs/real`` the evaluation runner's results (resumable), ``table.csv``
(``set,tracker,auc,precision_20,clips_scored`` then ``iou_<bin>`` and ``frames_<bin>`` per bin), ``table.md``
and ``figure.png`` (mean IoU per bin per tracker, one panel per set).
Exit 0, 1 when a job failed (named; its clip left out), 2 for bad input, 130 interrupted.
"""

from __future__ import annotations

import csv
import io
import math
import sys
from pathlib import Path

import numpy as np
import torch
from tqdm import tqdm

from saltorch.boxes import iou
from saltorch.data import SyntheticClip, open_clip, read_groundtruth
from saltorch.data.transforms import write_clip
from saltorch.errors import SaltorchError
from saltorch.evaluation.experiment import (
    RESUMES_CLIPS,
    at_least,
    command,
    experiment_parser,
    publish_experiment,
    scored_note,
    write_figure,
)
from saltorch.evaluation.jobs import find_clips, plan_jobs, resolve_trackers
from saltorch.evaluation.runner import run_job_groups
from saltorch.evaluation.viz import plt

TRACKERS = "saltorch,meanshift,camshift,kcf"
AREA_EDGES = (0.5, 0.8, 1.25, 2.0)
BIN_LABELS = ("<0.5", "0.5-0.8", "0.8-1.25", "1.25-2", ">2")
SETS = ("synthetic", "real")


def area_bins(groundtruth: torch.Tensor) -> np.ndarray:
    """Per frame, the bin of the box's area over the first frame's: ``(T,)`` int in 0 .. len(BIN_LABELS) - 1,
    -1 for frame 0 (the start box) and frames without a box."""
    boxes = groundtruth.double().numpy()
    area = boxes[:, 2] * boxes[:, 3]
    ratio = area / area[0]
    bins = np.digitize(ratio, AREA_EDGES)  # NaN ratios land past the last edge: masked below
    bins[np.isnan(ratio)] = -1
    bins[0] = -1
    return bins


def binned_ious(jobs, kinds: list[str], rows) -> dict[tuple[str, str], tuple[np.ndarray, np.ndarray]]:
    """Per (set, tracker): the summed IoU ``(bins,)`` and the frame count ``(bins,)`` over its scored clips."""
    sums: dict[tuple[str, str], tuple[np.ndarray, np.ndarray]] = {}
    for job, kind, row in zip(jobs, kinds, rows):
        empty = (np.zeros(len(BIN_LABELS)), np.zeros(len(BIN_LABELS), np.int64))
        total, count = sums.setdefault((kind, job.tracker), empty)
        if not row.scored:
            continue
        boxes = torch.from_numpy(read_groundtruth(job.boxes_path))
        truth = open_clip(job.clip_path).groundtruth[: len(boxes)]
        overlaps = iou(boxes, truth).numpy()
        bins = area_bins(truth)
        for index in range(len(BIN_LABELS)):
            total[index] += overlaps[bins == index].sum()
            count[index] += int((bins == index).sum())
    return sums


def scores_table(jobs, kinds: list[str], rows, trackers: list[str]) -> list[dict]:
    """Per set and tracker: mean AUC and precision@20 over the clips scored, mean IoU and frames per bin."""
    sums = binned_ious(jobs, kinds, rows)
    table = []
    for kind in SETS:
        for tracker in trackers:
            mine = [row for job, set_, row in zip(jobs, kinds, rows) if set_ == kind and job.tracker == tracker]
            if not mine:
                continue
            scored = [row for row in mine if row.scored]
            total, count = sums[(kind, tracker)]
            table.append({
                "set": kind, "tracker": tracker, "clips": len(mine), "clips_scored": len(scored),
                "auc": sum(r.auc for r in scored) / len(scored) if scored else None,
                "precision_20": sum(r.precision_20 for r in scored) / len(scored) if scored else None,
                "iou": [total[i] / count[i] if count[i] else None for i in range(len(BIN_LABELS))],
                "frames": count.tolist(),
            })
    return table


def _number(value: float | None, digits: int = 6) -> str:
    return "" if value is None else f"{value:.{digits}f}"


def table_csv(table: list[dict]) -> str:
    stream = io.StringIO()
    writer = csv.writer(stream, lineterminator="\n")
    writer.writerow(["set", "tracker", "auc", "precision_20", "clips_scored",
                     *(f"iou_{b}" for b in BIN_LABELS), *(f"frames_{b}" for b in BIN_LABELS)])
    for e in table:
        writer.writerow([e["set"], e["tracker"], _number(e["auc"]), _number(e["precision_20"]), e["clips_scored"],
                         *(_number(v) for v in e["iou"]), *e["frames"]])
    return stream.getvalue()


def table_markdown(table: list[dict], max_frames: int | None) -> str:
    lines = ["Success AUC, precision at 20 px and the mean IoU of the frames in each bin of the ground-truth box's "
             "area over the first frame's (frames in the bin in brackets); every tracker from the first box."]
    for kind in SETS:
        mine = [e for e in table if e["set"] == kind]
        if not mine:
            continue
        if kind == "real":
            what = "real clips" + (f", first {max_frames} frames" if max_frames else "")
        else:
            what = "synthetic shape_scale_change clips"
        counts = max(mine, key=lambda e: sum(e["frames"]))["frames"]
        lines += ["", f"{kind} ({mine[0]['clips']} {what}):", "",
                  "| tracker | AUC | P@20 | " + " | ".join(f"IoU {b} ({n})" for b, n in zip(BIN_LABELS, counts)) + " |",
                  "|---|---|---|" + "---|" * len(BIN_LABELS)]
        for e in mine:
            cells = [_number(v, 3) for v in e["iou"]]
            lines.append(f"| {e['tracker']}{scored_note(e)} | {_number(e['auc'], 3)} | {_number(e['precision_20'], 3)} | "
                         + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def plot(path: Path, table: list[dict], trackers: list[str]) -> None:
    kinds = [kind for kind in SETS if any(e["set"] == kind for e in table)]
    figure, axes = plt.subplots(1, len(kinds), figsize=(5.2 * len(kinds), 3.6), squeeze=False)
    width = 0.8 / len(trackers)
    for axis, kind in zip(axes[0], kinds):
        for index, tracker in enumerate(trackers):
            (entry,) = [e for e in table if e["set"] == kind and e["tracker"] == tracker]
            xs = [b + (index - (len(trackers) - 1) / 2) * width for b in range(len(BIN_LABELS))]
            values = [math.nan if v is None else v for v in entry["iou"]]
            axis.bar(xs, values, width, color=f"C{index}", label=f"{tracker} (AUC {_number(entry['auc'], 3)})")
        counts = max((e for e in table if e["set"] == kind), key=lambda e: sum(e["frames"]))["frames"]
        axis.set_xticks(range(len(BIN_LABELS)), [f"{b}\n{n} fr." for b, n in zip(BIN_LABELS, counts)], fontsize=8)
        axis.set(xlabel="ground-truth area / first frame's", ylabel="mean IoU", ylim=(0, 1.25),
                 title=f"shape change: {kind}")
        axis.set_yticks([0, 0.2, 0.4, 0.6, 0.8, 1.0])
        axis.grid(axis="y", alpha=0.3)
        axis.legend(fontsize=7, ncol=2, loc="upper center")  # above the bars: IoU is at most 1
    write_figure(figure, path)


def build_parser():
    parser = experiment_parser("python experiments/shape_change.py", __doc__.splitlines()[0], max_frames=100,
                               frames_help="first N frames of each real clip", trackers=TRACKERS)
    parser.add_argument("--seeds", type=int, default=6, help="synthetic clips, seeds 0 .. S-1")
    parser.add_argument("--synthetic-frames", type=int, default=150, help="frames per synthetic clip")
    return parser


@command(RESUMES_CLIPS)
def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_intermixed_args(argv)
    progress = not args.quiet
    at_least(args.workers, 1, "--workers")
    at_least(args.max_frames, 2, "--max-frames")
    if args.seeds < 0 or (args.seeds and args.synthetic_frames < 2):
        raise SaltorchError(f"--seeds {args.seeds} --synthetic-frames {args.synthetic_frames}: allowed: "
                            "seeds >= 0, frames >= 2")
    specs = resolve_trackers(args.trackers)
    trackers = [spec.name for spec in specs]
    real = find_clips(args.clips)
    synthetic = []
    for seed in tqdm(range(args.seeds), desc="clips", unit="clip", disable=not progress):
        clip = SyntheticClip("shape_scale_change", seed=seed, frames=args.synthetic_frames)
        write_clip(clip, args.out / "clips" / clip.name,
                   {"scenario": "shape_scale_change", "seed": seed, "frames": args.synthetic_frames})
        synthetic.append(args.out / "clips" / clip.name)
    groups = {"synthetic": plan_jobs(synthetic, specs, args.out / "runs" / "synthetic", args.config, args.overrides),
              "real": plan_jobs(real, specs, args.out / "runs" / "real", args.config, args.overrides, args.max_frames)}
    rows_by_set = run_job_groups(groups, args.workers, progress=progress,  # one pool for both sets
                                 summaries={kind: args.out / "runs" / kind for kind in SETS})
    jobs = [job for kind in SETS for job in groups[kind]]
    kinds = [kind for kind in SETS for _ in groups[kind]]
    rows = [row for kind in SETS for row in rows_by_set[kind]]
    table = scores_table(jobs, kinds, rows, trackers)
    markdown = table_markdown(table, args.max_frames)
    return publish_experiment(args.out, table_csv(table), markdown, lambda path: plot(path, table, trackers), rows)


if __name__ == "__main__":
    sys.exit(main())
