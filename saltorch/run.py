"""Track one clip and write its results: ``python -m saltorch.run CONFIG [key.sub=value ...]``.

Writes ``<output.dir>/<clip name>/``: ``boxes.txt`` (OTB format, 1-based pixels of the original frames),
``track.csv`` (box, score and phase per frame), ``fusion.csv`` (the feature set and the fusion weight of
each map per frame), ``metrics.json``, ``config.yaml`` (the resolved config),
``overlay.mp4`` and ``curves.png``. The folder appears only when everything in it is written: results go to
a hidden temporary folder that is renamed into place at the end, so a failed or interrupted run never leaves
a result that looks complete.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import shutil
import sys
import tempfile
import time
from pathlib import Path

import torch
from tqdm import tqdm

from saltorch.config import Config, dump_config, load_config
from saltorch.data import Clip, load_clip, write_groundtruth
from saltorch.errors import SaltorchError
from saltorch.metrics import evaluate, precision_curve, success_curve
from saltorch.tracker import SalientTracker, TrackResult
from saltorch.viz import plot_curves, write_overlay_video


def _native(boxes: torch.Tensor, clip: Clip) -> torch.Tensor:
    """Boxes in the clip's working pixels -> its original frames' pixels."""
    sx, sy = clip.scale
    return boxes.double() / torch.tensor([sx, sy, sx, sy], dtype=torch.float64)


def _native_groundtruth(clip: Clip) -> torch.Tensor | None:
    return None if clip.groundtruth is None else _native(clip.groundtruth, clip)


def write_results(folder: Path, clip: Clip, config: Config, result: TrackResult) -> dict:
    """Write every result file of one tracked clip into ``folder`` (which must exist); returns the metrics."""
    boxes = _native(result.boxes, clip)
    groundtruth = _native_groundtruth(clip)
    write_groundtruth(folder / "boxes.txt", boxes)
    with open(folder / "track.csv", "w") as out:
        out.write("frame,x,y,w,h,score,phase\n")
        for index, (box, score, phase) in enumerate(zip(boxes.tolist(), result.scores.tolist(), result.phases)):
            out.write(f"{index + 1},{box[0]:.2f},{box[1]:.2f},{box[2]:.2f},{box[3]:.2f},{score:.5f},{phase}\n")
    names = list(dict.fromkeys(name for weights in result.weights for name in weights))
    with open(folder / "fusion.csv", "w") as out:
        out.write(",".join(["frame", "feature_set"] + names) + "\n")
        for index, (feature_set, weights) in enumerate(zip(result.feature_sets, result.weights)):
            cells = [f"{weights[n]:.4f}" if n in weights else "" for n in names]
            out.write(",".join([str(index + 1), feature_set] + cells) + "\n")
    if groundtruth is not None:
        metrics = evaluate(boxes, groundtruth, result.seconds)
    else:
        fps = len(result.seconds) / sum(result.seconds) if sum(result.seconds) > 0 else 0.0
        metrics = {"auc": None, "precision_20": None, "center_error": None, "fps": fps, "frames": len(boxes)}
    metrics = {k: (None if isinstance(v, float) and not math.isfinite(v) else v) for k, v in metrics.items()}
    metrics["clip"] = clip.name
    (folder / "metrics.json").write_text(json.dumps(metrics, indent=2) + "\n")
    (folder / "config.yaml").write_text(dump_config(config))
    if config.output.video:
        # boxes are drawn on the working-size frames the tracker saw
        write_overlay_video(
            folder / "overlay.mp4",
            clip.frames(),
            result.boxes,
            clip.groundtruth,
            fps=getattr(clip, "fps", None) or 25.0,
            labels=result.phases,
        )
    if config.output.plots:
        if groundtruth is not None:
            success, precision = success_curve(boxes, groundtruth), precision_curve(boxes, groundtruth)
        else:
            success, precision = torch.zeros(21, dtype=torch.float64), torch.zeros(51, dtype=torch.float64)
        plot_curves(folder / "curves.png", success, precision, title=clip.name)
    return metrics


def publish(staging: Path, target: Path) -> None:
    """Move a finished staging folder to ``target``, replacing an older result only once the new one is whole."""
    if target.exists():
        old = target.with_name(f".{target.name}.old-{os.getpid()}")
        os.replace(target, old)
        os.replace(staging, target)
        shutil.rmtree(old, ignore_errors=True)
    else:
        os.replace(staging, target)


def track_clip(config: Config, show_progress: bool = True) -> tuple[Path, dict]:
    """Track the clip of ``config`` and write its result folder; returns the folder and the metrics."""
    torch.manual_seed(config.seed)
    clip = load_clip(config.data, seed=config.seed)
    tracker = SalientTracker(config)
    init_box = tracker.initial_box(clip)
    out_root = Path(config.output.dir)
    try:
        out_root.mkdir(parents=True, exist_ok=True)
    except OSError as error:
        raise SaltorchError(f"output.dir: cannot create {out_root} ({error.strerror})") from None
    staging = Path(tempfile.mkdtemp(prefix=f".{clip.name}.partial-", dir=out_root))
    try:
        with tqdm(total=len(clip), desc=clip.name, unit="frame", disable=not show_progress, leave=False) as bar:
            result = tracker.run(clip, init_box, progress=lambda done: bar.update(done - bar.n))
        metrics = write_results(staging, clip, config, result)
        target = out_root / clip.name
        publish(staging, target)
    except BaseException:
        shutil.rmtree(staging, ignore_errors=True)
        raise
    return target, metrics


def _summary(folder: Path, metrics: dict) -> str:
    def show(key: str, fmt: str, unit: str = "") -> str:
        value = metrics.get(key)
        return "n/a" if value is None else format(value, fmt) + unit

    return (
        f"{metrics['clip']}: {metrics['frames']} frames, AUC {show('auc', '.3f')}, "
        f"precision@20 {show('precision_20', '.3f')}, centre error {show('center_error', '.1f', ' px')}, "
        f"{show('fps', '.1f')} fps -> {folder}"
    )


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m saltorch.run",
        description="Track the salient object of a clip (Zhang et al., ACCV 2009) and write its results.",
    )
    parser.add_argument("config", help="YAML config, e.g. configs/default.yaml")
    parser.add_argument("overrides", nargs="*", metavar="key.sub=value", help="config overrides")
    parser.add_argument("--quiet", action="store_true", help="no progress bar")
    args = parser.parse_intermixed_args(argv)
    started = time.perf_counter()
    try:
        config = load_config(args.config, args.overrides)
        folder, metrics = track_clip(config, show_progress=not args.quiet)
    except SaltorchError as error:
        print(f"saltorch: error: {error}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("saltorch: interrupted; no result was written", file=sys.stderr)
        return 130
    print(_summary(folder, metrics) + f" ({time.perf_counter() - started:.1f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
