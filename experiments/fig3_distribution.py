"""The paper's Fig. 3: colour spatial distribution from a graph segmentation (eq. 6) against [Liu07]'s GMM.

    python experiments/fig3_distribution.py [--images DIR --masks DIR] --out DIR [--limit N] [key=value ...]

The paper shows the two maps side by side on Berkeley images and prints no numbers; this scores both maps on
images with ground-truth masks (default ../shared/data/saliency/ECSSD) with saltorch.saliency_eval, and
writes ``table.csv`` / ``table.md`` (the field's metrics of each: max F, S-measure, MAE, ...), ``figure.png``
(image / segmentation map / GMM map / mask rows, as Fig. 3) and ``scatter.png`` (each image's own best F,
segmentation against GMM), plus a paired comparison: on how many images each method is better.
"""

from __future__ import annotations

import argparse
import csv
import sys
from pathlib import Path

from saltorch.config import load_config
from saltorch.evaluation.experiment import ECSSD, add_arguments, command
from saltorch.evaluation.saliency import evaluate_folder
from saltorch.evaluation.viz import plt

MAPS = ("distribution_segmentation", "distribution_gmm")


@command("the same command starts again")
def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--images", type=Path, default=ECSSD / "images")
    parser.add_argument("--masks", type=Path, default=ECSSD / "masks")
    add_arguments(parser, out=True, overrides="config overrides")
    parser.add_argument("--limit", type=int, default=None)
    parser.add_argument("--max-side", type=int, default=320)
    args = parser.parse_intermixed_args(argv)
    config = load_config(None, args.overrides)
    table, millis = evaluate_folder(args.images, args.masks, args.out, config, maps=MAPS,
                                    max_side=args.max_side, limit=args.limit)
    with open(args.out / "per_image.csv") as handle:
        rows = list(csv.DictReader(handle))
    by_image: dict[str, dict[str, float]] = {}
    for row in rows:
        by_image.setdefault(row["image"], {})[row["map"]] = float(row["best_f"])  # each image's own best F
    pairs = [(v[MAPS[0]], v[MAPS[1]]) for v in by_image.values() if len(v) == 2]
    segmentation_wins = sum(s > g for s, g in pairs)
    figure, axis = plt.subplots(figsize=(4, 4))
    axis.scatter([g for _, g in pairs], [s for s, _ in pairs], s=10)
    axis.plot([0, 1], [0, 1], color="grey", lw=0.8)
    axis.set(xlabel="GMM: the image's best F", ylabel="segmentation: the image's best F", xlim=(0, 1), ylim=(0, 1),
             title=f"segmentation better on {segmentation_wins} / {len(pairs)}")
    figure.tight_layout()
    figure.savefig(args.out / "scatter.png", dpi=110)
    plt.close(figure)
    for row in table:
        print(f"{row['map']:>26}: max F {row['max_f']:.3f}  S {row['s_measure']:.3f}  MAE {row['mae']:.3f}  "
              f"{millis.get(row['map'], float('nan')):.1f} ms/image")
    print(f"segmentation better on {segmentation_wins} of {len(pairs)} images -> {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
