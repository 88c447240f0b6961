"""Config sweeps: saltorch over a grid or a random sample of config values, scored on a set of clips.

    python -m saltorch.sweep SPEC.yaml --clips DIR --out DIR [--workers W] [--threads N] [--backend local|ray]
                             [--ray-address ADDR] [--max-frames N]

The spec's keys, the points and what is written: :mod:`saltorch.evaluation.sweep`.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from saltorch.evaluation.experiment import REQUIRED, RESUMES, add_arguments, command
from saltorch.evaluation.runner import BACKENDS
from saltorch.evaluation.sweep import load_sweep_spec, run_sweep, sweep_markdown

__all__ = ["main"]

# -- command line -----------------------------------------------------------------------------------------


@command(RESUMES)
def main(argv: list[str] | None = None) -> int:
    """Exit 0, 1 when a job failed, 2 for bad input (one line), 130 interrupted."""
    parser = argparse.ArgumentParser(prog="python -m saltorch.sweep", description=__doc__.splitlines()[0])
    parser.add_argument("spec", type=Path, help="sweep spec YAML, e.g. configs/sweeps/fusion_weights.yaml")
    add_arguments(parser, clips=REQUIRED, out=True, max_frames=None, workers=1,
                  threads="torch and OpenCV threads: the override threads=N of every point (default: the config's)")
    parser.add_argument("--backend", choices=BACKENDS, default="local")
    parser.add_argument("--ray-address", default=None, help="Ray cluster address (default: start a local Ray)")
    args = add_arguments(parser, quiet="no progress bar").parse_args(argv)
    spec = load_sweep_spec(args.spec)
    rows = run_sweep(spec, args.clips, args.out, workers=args.workers, backend=args.backend,
                     max_frames=args.max_frames, ray_address=args.ray_address, progress=not args.quiet,
                     threads=args.threads)
    print("\n".join(sweep_markdown(spec, rows).splitlines()[:8]))
    print(f"-> {args.out}" + (" (best: best.yaml)" if rows and rows[0].auc is not None else ""))
    failed = [name for row in rows for name in row.failed]
    if failed:
        more = f"; and {len(failed) - 5} more" if len(failed) > 5 else ""
        print(f"saltorch: error: {len(failed)} jobs failed: {'; '.join(failed[:5])}{more} (a rerun retries them)",
              file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
