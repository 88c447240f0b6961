"""saltorch against the comparison trackers on a folder of annotated clips, all from the same start box.

    python experiments/compare_trackers.py [--clips DIR] --out DIR [--trackers saltorch,csrt,camshift,...]
                                           [--max-frames N] [--config YAML] [key=value ...]

Every clip folder under ``--clips`` (default ../shared/data/tracking) is tracked from its first ground-truth
box by saltorch (the config, ``tracker.init`` forced to ``groundtruth``) and by each comparison tracker of
:mod:`saltorch.baselines`. Boxes go to ``<out>/<tracker>/<clip>.txt`` (OTB text, original pixels) as each
clip finishes, so an interrupted run keeps them and a rerun skips them; ``table.csv`` (a row per tracker and
clip: ``tracker,clip,auc,precision_20,fps``) and ``table.md`` (mean AUC and precision per tracker, and each
tracker's mean AUC as a ratio of CSRT's) are written at the end.
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

import torch
from tqdm import tqdm

from saltorch.baselines import BASELINES, run_baseline
from saltorch.config import load_config
from saltorch.data import open_clip, read_groundtruth, write_groundtruth
from saltorch.errors import SaltorchError
from saltorch.metrics import evaluate
from saltorch.tracker import SalientTracker

TRACKING = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "tracking"


def track(name: str, clip, config) -> tuple[torch.Tensor, list[float]]:
    """Boxes ``(T, 4)`` in the clip's working pixels and seconds per frame."""
    if name == "saltorch":
        result = SalientTracker(config).run(clip)
        return result.boxes, result.seconds
    return run_baseline(name, clip, clip.groundtruth[0])


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--clips", type=Path, default=TRACKING)
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--trackers", default="saltorch,csrt,kcf,meanshift,camshift")
    parser.add_argument("--max-frames", type=int, default=None)
    parser.add_argument("--config", default=None)
    parser.add_argument("overrides", nargs="*", metavar="key.sub=value")
    args = parser.parse_intermixed_args(argv)
    try:
        config = load_config(args.config, [*args.overrides, "tracker.init=groundtruth"])
        trackers = [t.strip() for t in args.trackers.split(",") if t.strip()]
        unknown = [t for t in trackers if t != "saltorch" and t not in BASELINES]
        if unknown:
            raise SaltorchError(f"--trackers: unknown {unknown}, allowed: saltorch, {', '.join(BASELINES)}")
        if not args.clips.is_dir():
            raise SaltorchError(f"--clips {args.clips}: not a folder")
        folders = sorted(p for p in args.clips.iterdir() if p.is_dir())
        if not folders:
            raise SaltorchError(f"--clips {args.clips}: no clip folders")
        rows = []
        for folder in tqdm(folders, desc="clips", unit="clip"):
            clip = open_clip(str(folder), max_side=config.data.max_side)
            if args.max_frames is not None and args.max_frames < len(clip):
                clip = clip.slice(0, args.max_frames)
            sx, sy = clip.scale
            scale = torch.tensor([sx, sy, sx, sy], dtype=torch.float64)
            truth = clip.groundtruth.double() / scale
            for name in trackers:
                path = args.out / name / f"{folder.name}.txt"
                times_path = path.with_suffix(".seconds")
                if path.exists() and times_path.exists():
                    boxes = torch.from_numpy(read_groundtruth(path))
                    seconds = [float(v) for v in times_path.read_text().split()]
                else:
                    boxes, seconds = track(name, clip, config)
                    boxes = boxes.double() / scale
                    path.parent.mkdir(parents=True, exist_ok=True)
                    temporary = times_path.with_name(f".{times_path.name}.partial")
                    temporary.write_text(" ".join(f"{s:.6f}" for s in seconds) + "\n")
                    write_groundtruth(path, boxes)
                    os.replace(temporary, times_path)
                scores = evaluate(boxes, truth, seconds)
                rows.append((name, folder.name, scores["auc"], scores["precision_20"], scores["fps"]))
    except SaltorchError as error:
        print(f"saltorch: error: {error}", file=sys.stderr)
        return 2
    lines = ["tracker,clip,auc,precision_20,fps"] + [f"{t},{c},{a:.4f},{p:.4f},{f:.2f}" for t, c, a, p, f in rows]
    (args.out / "table.csv").write_text("\n".join(lines) + "\n")
    means = {}
    for name in trackers:
        mine = [r for r in rows if r[0] == name]
        means[name] = (sum(r[2] for r in mine) / len(mine), sum(r[3] for r in mine) / len(mine))
    markdown = ["| tracker | mean AUC | mean precision@20 | AUC / CSRT's |", "|---|---|---|---|"]
    for name, (auc, precision) in means.items():
        ratio = f"{auc / means['csrt'][0]:.2f}" if "csrt" in means and means["csrt"][0] > 0 else ""
        markdown.append(f"| {name} | {auc:.3f} | {precision:.3f} | {ratio} |")
    (args.out / "table.md").write_text("\n".join(markdown) + "\n")
    print("\n".join(markdown))
    return 0


if __name__ == "__main__":
    sys.exit(main())
