"""Ablation: every term of the particle weight left out in turn, and the paper's other variants, on real clips.

    python experiments/ablation.py [--clips DIR] --out DIR [--max-frames N] [--variants full,...] [--workers W]
                                   [--quiet] [key.sub=value ...]

The variants (:data:`VARIANTS`), each a config overlay on the defaults: ``full`` (the defaults); the terms of
the particle weight ``exp(a F + b Sc - Tc)`` left out: ``no_spatial_coherence`` (b = 0, eq. 13),
``no_displacement`` (beta1 = 0) and ``no_histogram`` (beta2 = 0) of eq. 14, ``no_temporal_coherence`` (both);
``product_form`` (the paper's ``F^a Sc^b exp(-Tc)``, same gains); and the method's other choices:
``static_only``, ``motion_only``, ``fixed_weights`` (no saliency-ratio weights, eq. 11), ``gmm_distribution``
([Liu07]'s GMM instead of the segmentation, eq. 6). The object term F alone is not left out: without it
nothing ties a box to the salient object. Every variant tracks the real clips (default
../shared/data/tracking, their first N frames) from the first ground-truth box; the overrides apply to all.

Out: ``<out>/runs/`` the evaluation runner's results (one tracker per variant, resumable), ``table.csv``
(``variant,config,auc,precision_20,auc_change,clips_scored,clips``; ``auc_change`` against ``full``),
``table.md`` and ``figure.png`` (a bar chart of mean AUC and precision@20 per variant).
Exit 0, 1 when a job failed (named; its clip left out), 2 for bad input, 130 interrupted.
"""

from __future__ import annotations

import csv
import io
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
from saltorch.evaluation.jobs import TrackerSpec
from saltorch.evaluation.results import tracker_means
from saltorch.evaluation.runner import evaluate_trackers
from saltorch.evaluation.viz import plt

REPO = Path(__file__).resolve().parents[1]
CONFIGS = REPO / "configs"

VARIANTS: dict[str, tuple[Path | None, str]] = {
    "full": (None, "the defaults: exp(a F + b Sc - Tc), saliency-ratio fusion, segmentation distribution"),
    "no_spatial_coherence": (CONFIGS / "no_spatial_coherence.yaml", "likelihood.spatial_gain=0 (no Sc, eq. 13)"),
    "no_displacement": (CONFIGS / "ablations" / "no_displacement.yaml",
                        "likelihood.displacement_gain=0 (eq. 14, beta1)"),
    "no_histogram": (CONFIGS / "ablations" / "no_histogram.yaml", "likelihood.histogram_gain=0 (eq. 14, beta2)"),
    "no_temporal_coherence": (CONFIGS / "no_temporal_coherence.yaml", "both eq. 14 gains 0 (no Tc)"),
    "product_form": (CONFIGS / "ablations" / "product_form.yaml", "likelihood.form=product: F^a Sc^b exp(-Tc)"),
    "static_only": (CONFIGS / "static_only.yaml", "fusion.selection=static (no motion features)"),
    "motion_only": (CONFIGS / "motion_only.yaml", "fusion.selection=motion (motion features after frame 1)"),
    "fixed_weights": (CONFIGS / "fixed_weights.yaml", "fusion.weighting=fixed (0.3 / 0.45 / 0.25, no eq. 11)"),
    "gmm_distribution": (CONFIGS / "gmm_distribution.yaml", "features.distribution.method=gmm ([Liu07], not eq. 6)"),
}
"""Variant name -> (config overlay, None for the defaults; what it changes)."""


def parse_variants(text: str) -> list[str]:
    names = [item.strip() for item in text.split(",") if item.strip()]
    for name in names:
        if name not in VARIANTS:
            raise SaltorchError(f"--variants: unknown variant {name!r}, allowed: {', '.join(VARIANTS)}")
    if not names or len(set(names)) != len(names):
        raise SaltorchError(f"--variants: got {text!r}, allowed: distinct comma-separated names of "
                            f"{', '.join(VARIANTS)}")
    return names


def tracker_spec(variant: str) -> TrackerSpec:
    """The runner's saltorch tracker for a variant, named by it (its folder under ``runs/``)."""
    path = VARIANTS[variant][0]
    return TrackerSpec(variant, config_path=None if path is None else str(path))


def variant_table(variants: list[str], rows) -> list[dict]:
    """Per variant: mean AUC and precision@20 over the clips scored, and the AUC's change from ``full``'s."""
    means = tracker_means(rows)
    full = means.get("full", {}).get("auc")
    table = []
    for variant in variants:
        m = means[variant]
        path = VARIANTS[variant][0]
        table.append({
            "variant": variant, "config": "" if path is None else str(path.relative_to(REPO)),
            "change": VARIANTS[variant][1], "auc": m["auc"], "precision_20": m["precision_20"],
            "auc_change": None if m["auc"] is None or full is None else m["auc"] - full,
            "clips_scored": m["scored"], "clips": m["clips"],
        })
    return table


def _number(value: float | None, digits: int, sign: bool = False) -> str:
    if value is None:
        return ""
    return f"{value:+.{digits}f}" if sign else f"{value:.{digits}f}"


def table_csv(table: list[dict]) -> str:
    stream = io.StringIO()
    writer = csv.writer(stream, lineterminator="\n")
    writer.writerow(["variant", "config", "auc", "precision_20", "auc_change", "clips_scored", "clips"])
    for e in table:
        writer.writerow([e["variant"], e["config"], _number(e["auc"], 6), _number(e["precision_20"], 6),
                         _number(e["auc_change"], 6, sign=True), e["clips_scored"], e["clips"]])
    return stream.getvalue()


def table_markdown(table: list[dict], max_frames: int | None) -> str:
    clips = max((e["clips"] for e in table), default=0)
    cut = f", first {max_frames} frames" if max_frames else ""
    lines = [f"Mean over {clips} clips{cut}, from the first ground-truth box.", ""]
    lines += markdown_table(["variant", "what changes", "mean AUC", "AUC vs full", "mean precision@20"], (
        [e["variant"] + scored_note(e), e["change"], _number(e["auc"], 3), _number(e["auc_change"], 3, sign=True),
         _number(e["precision_20"], 3)] for e in table))
    return "\n".join(lines) + "\n"


def plot(path: Path, table: list[dict]) -> None:
    figure, axis = plt.subplots(figsize=(7.2, 0.34 * len(table) + 1.3))
    ys = range(len(table))
    height = 0.4
    aucs = [e["auc"] or 0.0 for e in table]
    precisions = [e["precision_20"] or 0.0 for e in table]
    axis.barh([y - height / 2 for y in ys], aucs, height, color="C0", label="mean AUC")
    axis.barh([y + height / 2 for y in ys], precisions, height, color="C1", alpha=0.7, label="mean precision@20")
    for y, e in zip(ys, table):
        axis.text(aucs[y], y - height / 2, f" {_number(e['auc'], 3)}", va="center", fontsize=7)
    full = next((e["auc"] for e in table if e["variant"] == "full"), None)
    if full is not None:
        axis.axvline(full, color="C0", ls="--", lw=0.8)
    axis.set_yticks(list(ys), [e["variant"] for e in table], fontsize=8)
    axis.invert_yaxis()
    axis.set(xlim=(0, 1), xlabel="score", title="ablation (dashed: full's AUC)")
    axis.grid(axis="x", alpha=0.3)
    axis.legend(fontsize=7, loc="lower right")
    write_figure(figure, path)


def build_parser():
    parser = experiment_parser("python experiments/ablation.py", __doc__.splitlines()[0], max_frames=100,
                               config=False, overrides="overrides of every variant's config")
    parser.add_argument("--variants", default=",".join(VARIANTS), help="comma-separated (default: all)")
    return parser


@command()
def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_intermixed_args(argv)
    variants = parse_variants(args.variants)
    rows = evaluate_trackers(args.clips, [tracker_spec(v) for v in variants], args.out / "runs",
                             overrides=args.overrides, max_frames=args.max_frames, workers=args.workers,
                             progress=not args.quiet)
    table = variant_table(variants, rows)
    markdown = table_markdown(table, args.max_frames)
    return publish_experiment(args.out, table_csv(table), markdown, lambda path: plot(path, table), rows)


if __name__ == "__main__":
    sys.exit(main())
