"""The paper's Fig. 5: tracking through a global illumination change, saltorch against mean-shift and KCF.

    python experiments/illumination.py [--clips DIR] --out DIR [--max-frames N] [--workers W]
                                       [--trackers saltorch,meanshift,kcf] [--gains 1,0.6,0.35,0.2]
                                       [--gammas 1,1.5,2.2,3] [--config YAML] [--quiet] [key.sub=value ...]

Each real clip (default ../shared/data/tracking, its first N frames) is relit by a ramp that goes linearly
from no change on the first frame to the given strength on the last (saltorch.data.transforms): a global gain
``I * g`` (clipped to [0, 1]) and a gamma ``I ** gamma``. The paper shows one clip darkening; this measures the
success AUC against the ramp's strength, every tracker from the clip's first ground-truth box.

Out: ``<out>/clips/<clip>-<kind><strength>/`` the relit clips (lossless PNG, written once and reused;
``<clip>-none`` for strength 1), ``<out>/runs/`` the evaluation runner's results on them (resumable: a rerun
tracks only what is missing), ``table.csv`` (``kind,strength,tracker,auc,precision_20,clips_scored,clips``:
means over the clips), ``table.md`` and ``figure.png`` (mean AUC against strength, one panel per ramp kind).
Strength 1 (the clip as it is) is always run, as the reference.
Exit 0, 1 when a job failed (its clip is left out of the means and named), 2 for bad input, 130 interrupted.
"""

from __future__ import annotations

import csv
import io
import sys
from pathlib import Path

from tqdm import tqdm

from saltorch.data import open_clip
from saltorch.data.transforms import illumination_ramp_clip, write_clip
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

TRACKERS = "saltorch,meanshift,kcf"
GAINS = "1,0.6,0.35,0.2"
GAMMAS = "1,1.5,2.2,3"
KIND_TITLES = {"gain": "global gain ramp 1 -> g", "gamma": "gamma ramp 1 -> gamma"}


def parse_strengths(text: str, option: str) -> list[float]:
    """``"0.6,0.35"`` -> ``[1.0, 0.6, 0.35]``: distinct finite numbers > 0 in the order given, after 1 (no
    change: the reference every ramp is compared with) when it is not given."""
    values = []
    for item in (part.strip() for part in text.split(",")):
        try:
            value = float(item)
        except ValueError:
            raise SaltorchError(f"{option}: {item!r} is not a number (expected e.g. {GAINS})") from None
        if not value > 0 or value == float("inf"):
            raise SaltorchError(f"{option}: got {item}, allowed: finite numbers > 0")
        values.append(value)
    if not values or len(set(values)) != len(values):
        raise SaltorchError(f"{option}: got {text!r}, allowed: distinct comma-separated numbers > 0")
    return values if 1.0 in values else [1.0, *values]


def variant_name(clip: str, kind: str, strength: float) -> str:
    """The folder of ``clip`` relit by a ramp; the strength-1 ramps of both kinds are the clip itself."""
    return f"{clip}-none" if strength == 1 else f"{clip}-{kind}{strength:g}"


def write_variants(clips_dir: Path, out: Path, ramps: dict[str, list[float]], max_frames: int | None,
                   progress: bool = True) -> dict[tuple[str, float], list[str]]:
    """Write every clip under ``clips_dir`` (cut to ``max_frames``) under every ramp to ``<out>/clips``.

    Returns:
        ``(kind, strength)`` -> the relit clips' folder names, one per source clip.
    """
    sources = find_clips(clips_dir)
    plan = [(source, kind, strength)
            for source in sources for kind, strengths in ramps.items() for strength in strengths]
    variants: dict[tuple[str, float], list[str]] = {}
    for source, kind, strength in tqdm(plan, desc="clips", unit="clip", disable=not progress):
        clip = open_clip(source)
        if max_frames is not None and max_frames < len(clip):
            clip = clip.slice(0, max_frames)
        name = variant_name(source.name, kind, strength)
        description = {"source": str(source.resolve()), "frames": len(clip),
                       "ramp": "none" if strength == 1 else {"kind": kind, "strength": strength}}
        write_clip(illumination_ramp_clip(clip, kind, strength), out / "clips" / name, description)
        variants.setdefault((kind, strength), []).append(name)
    return variants


def mean_scores(rows, variants: dict[tuple[str, float], list[str]], trackers: list[str]) -> list[dict]:
    """Per ramp, strength and tracker: the mean AUC and precision@20 over the clips scored."""
    by_key = {(row.tracker, row.clip): row for row in rows}
    table = []
    for (kind, strength), names in variants.items():
        for tracker in trackers:
            scored = [by_key[(tracker, n)] for n in names if by_key[(tracker, n)].scored]
            table.append({
                "kind": kind, "strength": strength, "tracker": tracker,
                "clips": len(names), "clips_scored": len(scored),
                "auc": sum(r.auc for r in scored) / len(scored) if scored else None,
                "precision_20": sum(r.precision_20 for r in scored) / len(scored) if scored else None,
            })
    return table


def table_csv(table: list[dict]) -> str:
    stream = io.StringIO()
    writer = csv.writer(stream, lineterminator="\n")
    writer.writerow(["kind", "strength", "tracker", "auc", "precision_20", "clips_scored", "clips"])
    for row in table:
        writer.writerow([row["kind"], f"{row['strength']:g}", row["tracker"],
                         "" if row["auc"] is None else f"{row['auc']:.6f}",
                         "" if row["precision_20"] is None else f"{row['precision_20']:.6f}",
                         row["clips_scored"], row["clips"]])
    return stream.getvalue()


def table_markdown(table: list[dict], trackers: list[str], frames: int | None) -> str:
    clips = max((r["clips"] for r in table), default=0)
    cut = f" (first {frames} frames)" if frames else ""
    lines = [f"Mean success AUC (precision at 20 px) over {clips} clips{cut}, every tracker from the first "
             "ground-truth box; the ramp goes from no change on the first frame to the strength on the last."]
    for kind in dict.fromkeys(r["kind"] for r in table):
        lines += ["", f"| {kind} on the last frame | " + " | ".join(trackers) + " |", "|---|" + "---|" * len(trackers)]
        for strength in dict.fromkeys(r["strength"] for r in table if r["kind"] == kind):
            cells = []
            for tracker in trackers:
                (row,) = [r for r in table if (r["kind"], r["strength"], r["tracker"]) == (kind, strength, tracker)]
                cell = "" if row["auc"] is None else f"{row['auc']:.3f} ({row['precision_20']:.2f})"
                if row["auc"] is not None and row["clips_scored"] < row["clips"]:
                    cell += f" [{row['clips_scored']} of {row['clips']} clips]"
                cells.append(cell)
            lines.append(f"| {strength:g} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def plot(path: Path, table: list[dict], trackers: list[str]) -> None:
    kinds = list(dict.fromkeys(r["kind"] for r in table))
    figure, axes = plt.subplots(1, len(kinds), figsize=(4.4 * len(kinds), 3.6), squeeze=False)
    for axis, kind in zip(axes[0], kinds):
        for index, tracker in enumerate(trackers):
            points = sorted((r["strength"], r["auc"]) for r in table
                            if r["kind"] == kind and r["tracker"] == tracker and r["auc"] is not None)
            if points:
                axis.plot(*zip(*points), marker="o", color=f"C{index}", label=tracker)
        if kind == "gain":
            axis.invert_xaxis()  # stronger change to the right on both panels
        axis.set(xlabel=f"{kind} on the last frame", ylabel="mean success AUC", title=KIND_TITLES[kind], ylim=(0, 1))
        axis.grid(alpha=0.3)
        axis.legend(fontsize=8)
    write_figure(figure, path)


def build_parser():
    parser = experiment_parser("python experiments/illumination.py", __doc__.splitlines()[0], max_frames=100,
                               trackers=TRACKERS)
    parser.add_argument("--gains", default=GAINS, help="gains on the last frame")
    parser.add_argument("--gammas", default=GAMMAS, help="gammas on the last frame")
    return parser


@command(RESUMES_CLIPS)
def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_intermixed_args(argv)
    at_least(args.max_frames, 1, "--max-frames")
    at_least(args.workers, 1, "--workers")
    specs = resolve_trackers(args.trackers)
    trackers = [spec.name for spec in specs]
    ramps = {"gain": parse_strengths(args.gains, "--gains"), "gamma": parse_strengths(args.gammas, "--gammas")}
    find_clips(args.clips)  # a bad folder is reported before anything is written
    variants = write_variants(args.clips, args.out, ramps, args.max_frames, progress=not args.quiet)
    # only this run's variants: <out>/clips may hold others from earlier runs with other strengths
    folders = [args.out / "clips" / name for name in dict.fromkeys(n for names in variants.values() for n in names)]
    jobs = plan_jobs(folders, specs, args.out / "runs", args.config, args.overrides)
    rows = run_jobs(jobs, args.workers, progress=not args.quiet)
    summarise(rows, args.out / "runs")
    table = mean_scores(rows, variants, trackers)
    markdown = table_markdown(table, trackers, args.max_frames)
    return publish_experiment(args.out, table_csv(table), markdown, lambda path: plot(path, table, trackers), rows,
                              left_out="Left out of the means:")


if __name__ == "__main__":
    sys.exit(main())
