"""Score the static saliency maps and the detection on images with ground-truth masks.

    python -m saltorch.saliency_eval --images DIR --masks DIR --out DIR [--config YAML] [--save-maps]
                                     [--max-side 320] [--limit N] [--resume] [--skip-bad] [--threads N]
                                     [key=value ...]

The maps, the scores and what is written: :mod:`saltorch.evaluation.saliency`.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from saltorch.config import load_config
from saltorch.evaluation.saliency import EvalError, evaluate_folder

__all__ = ["main"]

def main(argv: list[str] | None = None) -> int:
    """Exit 0, 2 for bad input (one line), 130 interrupted."""
    from saltorch.evaluation.experiment import add_arguments, run_command

    parser = argparse.ArgumentParser(prog="python -m saltorch.saliency_eval", description=__doc__.splitlines()[0])
    parser.add_argument("--images", required=True, type=Path,
                        help="image folder (with --masks), or a data set's root: DUTS-TR-Image/ + DUTS-TR-Mask/, "
                             "images/ + masks/, ...")
    parser.add_argument("--masks", type=Path, default=None, help="mask folder, files paired with the images by stem")
    add_arguments(parser, out=True, config="YAML config (default: the built-in defaults)",
                  threads="torch and OpenCV threads: the override threads=N (default: the config's)")
    parser.add_argument("--max-side", type=int, default=320, help="long side the maps are computed at")
    parser.add_argument("--limit", type=int, default=None, help="score only the first N images")
    parser.add_argument("--save-maps", action="store_true", help="write every map as an 8-bit PNG")
    parser.add_argument("--resume", action="store_true", help="keep the images per_image.csv already holds")
    parser.add_argument("--skip-bad", action="store_true", help="skip unreadable or unmatched files with a warning")
    args = add_arguments(parser, quiet="no progress bar", overrides="config overrides").parse_intermixed_args(argv)

    def score() -> int:
        if args.max_side is not None and args.max_side < 16:
            raise EvalError(f"--max-side: got {args.max_side}, allowed: an integer >= 16")
        if args.threads is not None and args.threads < 1:
            raise EvalError(f"--threads: got {args.threads}, allowed: an integer >= 1")
        threads = [] if args.threads is None else [f"threads={args.threads}"]
        config = load_config(args.config, [*args.overrides, *threads])
        table, _ = evaluate_folder(
            args.images, args.masks, args.out, config, max_side=args.max_side, limit=args.limit,
            save_maps=args.save_maps, resume=args.resume, skip_bad=args.skip_bad, show_progress=not args.quiet,
        )
        for row in table:
            print(f"{row['map']:>26}: max F {row['max_f']:.3f}  S {row['s_measure']:.3f}  MAE {row['mae']:.3f}  "
                  f"max E {row['max_e']:.3f}  wF {row['weighted_f']:.3f}"
                  + (f"  box F {row['box_f']:.3f}" if row["box_f"] is not None else ""))
        print(f"-> {args.out}")
        return 0

    return run_command(score, "per_image.csv keeps the images that finished (--resume goes on)")


if __name__ == "__main__":
    sys.exit(main())
