"""The paper's Fig. 7: attention rebuilt on a new object after the tracked one leaves.

    python experiments/attention_rebuilding.py [--clips DIR] --out DIR [--max-frames N] [--cut C] [--seeds S]
                                               [--synthetic-frames T] [--workers W] [--trackers saltorch,csrt]
                                               [--config YAML] [--quiet] [key.sub=value ...]

Two kinds of clip, each with an object that leaves and a new one that comes:
(a) synthetic ``attention_shift`` clips, seeds 0 .. S-1, T frames each (object A leaves through one side,
    B enters through another three frames later);
(b) real splices (saltorch.data.transforms.splice_clips): the first C frames of real clip i (default
    ../shared/data/tracking), then the first N - C frames of clip i + 1 resized to clip i's size, so at the
    cut the scene and its object are replaced; the ground truth is clip i's box, then clip i + 1's.
Every tracker starts from A's first box. For each clip: the frames from the new object's first frame until
the tracker holds it (the first frame of a run of at least 3 frames with IoU > 0.5 against the new object's
box), or ``never`` within the clip. saltorch is the method under test; the comparison trackers have no
attention shifting and are there for contrast.

Out: ``<out>/clips/`` the clips (lossless PNG, with ``object0_rect.txt`` / ``object1_rect.txt``; written
once, reused), ``<out>/runs/`` the evaluation runner's results (resumable), ``table.csv``
(``set,clip,new_object_frame,frames,tracker,held_from,frames_to_hold,best_iou,auc``; ``frames_to_hold`` is
``never`` when not held, ``best_iou`` the highest IoU with the new object from its first frame on),
``table.md`` (per clip, and per tracker how many clips and the median frames) and ``figure.png`` (frames to
hold per clip; IoU with the leaving and the new object over the first synthetic clip and the first splice).
Exit 0, 1 when a job failed (named; its clip left out), 2 for bad input, 130 interrupted.
"""

from __future__ import annotations

import argparse
import csv
import io
import statistics
import sys
from collections.abc import Callable
from pathlib import Path

import numpy as np
import torch
from tqdm import tqdm

from saltorch.boxes import iou
from saltorch.data import SyntheticClip, open_clip, read_groundtruth
from saltorch.data.transforms import splice_clips, write_clip
from saltorch.errors import SaltorchError
from saltorch.evaluation.experiment import (
    RESUMES_CLIPS,
    at_least,
    command,
    experiment_parser,
    publish_experiment,
    write_figure,
)
from saltorch.evaluation.jobs import find_clips, plan_jobs, resolve_trackers
from saltorch.evaluation.results import summarise
from saltorch.evaluation.runner import run_jobs
from saltorch.evaluation.viz import plt

TRACKERS = "saltorch,csrt"
HOLD_FRAMES = 3
HOLD_IOU = 0.5
NEVER = "never"


def frames_to_hold(boxes: torch.Tensor, target: torch.Tensor, start: int, run: int = HOLD_FRAMES,
                   threshold: float = HOLD_IOU) -> int | None:
    """Frames from ``start`` until the first of ``run`` consecutive frames with IoU > ``threshold``.

    Args:
        boxes: ``(T, 4)`` the track.
        target: ``(T, 4)`` the new object's boxes, NaN where it is absent (IoU 0 there).
        start: the new object's first frame.

    Returns:
        The frame offset from ``start`` of that run's first frame, None when no such run ends in the clip.
    """
    good = (iou(boxes[start:], target[start:]) > threshold).numpy().astype(np.int64)
    if len(good) < run:
        return None
    runs = np.convolve(good, np.ones(run, np.int64), mode="valid")  # runs[f] = good frames in f .. f + run - 1
    held = np.flatnonzero(runs == run)
    return int(held[0]) if held.size else None


def synthetic_plan(seeds: int, frames: int) -> list[tuple[str, str, dict, Callable]]:
    """``(set, folder name, description, make the clip)`` of each synthetic clip."""
    return [("synthetic", f"synthetic-attention_shift-s{seed}",
             {"scenario": "attention_shift", "seed": seed, "frames": frames},
             lambda seed=seed: SyntheticClip("attention_shift", seed=seed, frames=frames)) for seed in range(seeds)]


def splice_plan(clips_dir: Path, cut: int, frames: int) -> list[tuple[str, str, dict, Callable]]:
    """``(set, folder name, description, make the clip)`` of each splice: clip i's first ``cut`` frames, then
    clip i + 1's first ``frames - cut`` (cyclically). The clips are checked here, before anything is written."""
    sources = find_clips(clips_dir)
    if len(sources) < 2:
        raise SaltorchError(f"--clips {clips_dir}: splices need at least two clips, found {len(sources)}")
    after = frames - cut
    plan = []
    for index, source in enumerate(sources):
        following = sources[(index + 1) % len(sources)]
        first, second = open_clip(source), open_clip(following)
        if len(first) < cut:
            raise SaltorchError(f"--cut {cut}: clip {first.name} has only {len(first)} frames")
        if len(second) < after:
            raise SaltorchError(f"--max-frames {frames} with --cut {cut}: clip {second.name} has only "
                                f"{len(second)} frames, {after} are needed after the cut")
        for clip in (first, second):
            if clip.groundtruth is None or torch.isnan(clip.groundtruth[0]).any():
                raise SaltorchError(f"--clips: {clip.name} has no ground-truth box on its first frame")
        description = {"first": str(source.resolve()), "second": str(following.resolve()), "cut": cut, "frames": frames}
        plan.append(("splice", f"{first.name}+{second.name}-cut{cut}", description,
                     lambda first=first, second=second: splice_clips(first, second.slice(0, after), cut)))
    return plan


def write_clips(plan, out: Path, progress: bool = True) -> list[tuple[str, Path]]:
    """Write (or reuse) every planned clip under ``<out>/clips``: ``(set, folder)`` each."""
    clips = []
    for kind, name, description, make in tqdm(plan, desc="clips", unit="clip", disable=not progress):
        write_clip(make(), out / "clips" / name, description)
        clips.append((kind, out / "clips" / name))
    return clips


def hold_table(clips: list[tuple[str, Path]], jobs, rows) -> list[dict]:
    """One entry per clip and tracker (in the jobs' tracker order): when the new object is first there, when
    the track holds it, and the track's best IoU with it."""
    by_key = {(row.tracker, row.clip): (job, row) for job, row in zip(jobs, rows)}
    trackers = list(dict.fromkeys(job.tracker for job in jobs))
    table = []
    for kind, folder in clips:
        new_object = torch.from_numpy(read_groundtruth(folder / "object1_rect.txt"))
        present = np.flatnonzero(~np.isnan(new_object[:, 0].numpy()))
        start = int(present[0]) if present.size else None
        for tracker in trackers:
            job, row = by_key[(tracker, folder.name)]
            entry = {"set": kind, "clip": folder.name, "new_object_frame": start, "frames": len(new_object),
                     "tracker": tracker, "held_from": None, "frames_to_hold": None, "best_iou": None,
                     "auc": row.auc, "failed": row.failed, "boxes": job.boxes_path, "folder": folder}
            if not entry["failed"] and start is not None:
                boxes = torch.from_numpy(read_groundtruth(job.boxes_path))
                entry["best_iou"] = float(iou(boxes[start:], new_object[start:]).max())
                offset = frames_to_hold(boxes, new_object, start)
                if offset is not None:
                    entry["held_from"], entry["frames_to_hold"] = start + offset, offset
            table.append(entry)
    return table


def _hold_cell(entry: dict) -> str:
    if entry["failed"]:
        return "failed"
    return NEVER if entry["frames_to_hold"] is None else str(entry["frames_to_hold"])


def _best_cell(entry: dict) -> str:
    return "" if entry["best_iou"] is None else f" ({entry['best_iou']:.2f})"


def table_csv(table: list[dict]) -> str:
    stream = io.StringIO()
    writer = csv.writer(stream, lineterminator="\n")
    writer.writerow(["set", "clip", "new_object_frame", "frames", "tracker", "held_from", "frames_to_hold", "best_iou",
                     "auc"])
    for e in table:
        writer.writerow([e["set"], e["clip"], "" if e["new_object_frame"] is None else e["new_object_frame"],
                         e["frames"], e["tracker"], "" if e["held_from"] is None else e["held_from"], _hold_cell(e),
                         "" if e["best_iou"] is None else f"{e['best_iou']:.6f}",
                         "" if e["auc"] is None else f"{e['auc']:.6f}"])
    return stream.getvalue()


def summary_lines(table: list[dict], trackers: list[str]) -> list[str]:
    lines = ["| set | tracker | new object held | median frames to hold (held clips) | mean best IoU with it "
             "| mean AUC |", "|---|---|---|---|---|---|"]
    for kind in dict.fromkeys(e["set"] for e in table):
        for tracker in trackers:
            mine = [e for e in table if e["set"] == kind and e["tracker"] == tracker and not e["failed"]]
            held = [e["frames_to_hold"] for e in mine if e["frames_to_hold"] is not None]
            aucs = [e["auc"] for e in mine if e["auc"] is not None]
            best = [e["best_iou"] for e in mine if e["best_iou"] is not None]
            median = f"{statistics.median(held):g}" if held else ""
            mean_auc = f"{sum(aucs) / len(aucs):.3f}" if aucs else ""
            mean_best = f"{sum(best) / len(best):.3f}" if best else ""
            lines.append(f"| {kind} | {tracker} | {len(held)} of {len(mine)} | {median} | {mean_best} | {mean_auc} |")
    return lines


def table_markdown(table: list[dict], trackers: list[str], rows) -> str:
    lines = [f"Frames from the new object's first frame until the track holds it ({HOLD_FRAMES} frames in a row "
             f"with IoU > {HOLD_IOU}); every tracker from the first object's first box.", ""]
    lines += summary_lines(table, trackers)
    lines += ["", "Per clip (new object from frame, of the clip's frames), frames to hold (best IoU with it):", "",
              "| clip | new object at | " + " | ".join(trackers) + " |", "|---|---|" + "---|" * len(trackers)]
    for clip in dict.fromkeys(e["clip"] for e in table):
        mine = {e["tracker"]: e for e in table if e["clip"] == clip}
        first = next(iter(mine.values()))
        lines.append(f"| {clip} | {first['new_object_frame']} of {first['frames']} | "
                     + " | ".join(_hold_cell(mine[t]) + _best_cell(mine[t]) for t in trackers) + " |")
    failed = [row for row in rows if row.failed]
    if failed:
        lines += ["", "Failed:", ""] + [f"- {r.tracker} / {r.clip}: {r.note}" for r in failed]
    return "\n".join(lines) + "\n"


def plot_example(axis, entry: dict) -> None:
    """IoU of one track with the leaving and the new object over its clip."""
    boxes = torch.from_numpy(read_groundtruth(entry["boxes"]))
    for k, label in ((0, "leaving object"), (1, "new object")):
        target = torch.from_numpy(read_groundtruth(entry["folder"] / f"object{k}_rect.txt"))
        axis.plot(iou(boxes, target).numpy(), label=f"IoU with the {label}", color=f"C{k + 2}")
    if entry["new_object_frame"] is not None:
        axis.axvline(entry["new_object_frame"], color="grey", ls="--", lw=0.8, label="new object appears")
    if entry["held_from"] is not None:
        axis.axvline(entry["held_from"], color="black", ls=":", lw=1, label="held")
    axis.axhline(HOLD_IOU, color="grey", lw=0.5)
    axis.set(ylabel="IoU", ylim=(0, 1.02))
    axis.set_title(f"{entry['tracker']} on {entry['clip']}", fontsize=9)
    axis.grid(alpha=0.3)
    axis.legend(fontsize=6, loc="upper right")


def plot(path: Path, table: list[dict], trackers: list[str]) -> None:
    """Frames to hold per clip and tracker (left); the first tracker's IoU over the first clip of each set that
    it ran on (right, one panel per set)."""
    clips = list(dict.fromkeys(e["clip"] for e in table))
    examples = []
    for kind in dict.fromkeys(e["set"] for e in table):
        ran = [e for e in table if e["set"] == kind and e["tracker"] == trackers[0] and not e["failed"]]
        examples += ran[:1]
    figure = plt.figure(figsize=(11, max(3.6, 0.26 * len(clips) + 1.2)))
    grid = figure.add_gridspec(max(len(examples), 1), 2, width_ratios=[1.1, 1])
    bars = figure.add_subplot(grid[:, 0])
    height = 0.8 / len(trackers)
    labelled = set()
    for index, tracker in enumerate(trackers):
        for position, clip in enumerate(clips):
            (entry,) = [e for e in table if e["clip"] == clip and e["tracker"] == tracker]
            y = position + (index - (len(trackers) - 1) / 2) * height
            held = entry["frames_to_hold"] is not None
            if not held and (entry["failed"] or entry["new_object_frame"] is None):
                continue
            label = tracker if held else f"{tracker}: never held"
            style = ({"color": f"C{index}"} if held
                     else {"color": "none", "edgecolor": f"C{index}", "hatch": "///", "lw": 0.8})
            # never held: the bar runs to the clip's end, hatched
            width = entry["frames_to_hold"] if held else entry["frames"] - entry["new_object_frame"]
            bars.barh(y, width, height, label=None if label in labelled else label, **style)
            bars.text(width, y, f" {entry['frames_to_hold']}" if held else f" {NEVER}", va="center", fontsize=6)
            labelled.add(label)
    bars.set_yticks(range(len(clips)), clips, fontsize=7)
    bars.invert_yaxis()
    bars.set(xlabel="frames until the new object is held", title="attention rebuilding")
    bars.grid(axis="x", alpha=0.3)
    bars.legend(fontsize=7, loc="lower right")
    for row, entry in enumerate(examples):
        axis = figure.add_subplot(grid[row, 1])
        plot_example(axis, entry)
        if row == len(examples) - 1:
            axis.set_xlabel("frame")
    write_figure(figure, path)


def build_parser() -> argparse.ArgumentParser:
    parser = experiment_parser("python experiments/attention_rebuilding.py", __doc__.splitlines()[0],
                               max_frames=120, frames_help="frames of each splice", trackers=TRACKERS)
    parser.add_argument("--cut", type=int, default=50, help="frames of the first clip in a splice")
    parser.add_argument("--seeds", type=int, default=10, help="synthetic clips, seeds 0 .. S-1")
    parser.add_argument("--synthetic-frames", type=int, default=80, help="frames per synthetic clip")
    return parser


def check_arguments(args: argparse.Namespace) -> None:
    at_least(args.workers, 1, "--workers")
    at_least(args.seeds, 0, "--seeds")
    if args.seeds:
        at_least(args.synthetic_frames, 20, "--synthetic-frames")
    if args.clips is not None and not 1 <= args.cut < args.max_frames:
        raise SaltorchError(f"--cut: got {args.cut}, allowed: 1 .. --max-frames - 1 = {args.max_frames - 1}")


@command(RESUMES_CLIPS)
def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_intermixed_args(argv)
    progress = not args.quiet
    check_arguments(args)
    specs = resolve_trackers(args.trackers)
    trackers = [spec.name for spec in specs]
    find_clips(args.clips)
    plan = synthetic_plan(args.seeds, args.synthetic_frames) + splice_plan(args.clips, args.cut, args.max_frames)
    clips = write_clips(plan, args.out, progress)
    jobs = plan_jobs([folder for _, folder in clips], specs, args.out / "runs", args.config, args.overrides)
    rows = run_jobs(jobs, args.workers, progress=progress)
    summarise(rows, args.out / "runs")
    table = hold_table(clips, jobs, rows)
    markdown = table_markdown(table, trackers, rows)
    return publish_experiment(args.out, table_csv(table), markdown, lambda path: plot(path, table, trackers), rows,
                              summary="\n".join(summary_lines(table, trackers)), left_out=None)


if __name__ == "__main__":
    sys.exit(main())
