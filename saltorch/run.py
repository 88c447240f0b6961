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
import shutil
import sys
import tempfile
import time
from pathlib import Path

import cv2
import torch
from tqdm import tqdm

from saltorch.config import Config, dump_config, load_config
from saltorch.data import Clip, load_clip, open_clip, write_groundtruth
from saltorch.data.stream import CameraStream, parse_source
from saltorch.errors import SaltorchError
from saltorch.experiment import add_arguments, command
from saltorch.metrics import evaluate, precision_curve, success_curve
from saltorch.outputs import publish_folder
from saltorch.protocol import TrackResult, result_of_steps
from saltorch.tracker import SalientTracker
from saltorch.viz import plot_curves, to_uint8_image, write_overlay_video

__all__ = [
    "main",
    "track_clip",
    "track_stream",
    "write_object_tracks",
    "write_results",
]


def write_results(folder: Path, clip: Clip, config: Config, result: TrackResult) -> dict:
    """Write every result file of one tracked clip into ``folder`` (which must exist); returns the metrics."""
    boxes = clip.to_native(result.boxes)
    groundtruth = clip.native_groundtruth
    write_groundtruth(folder / "boxes.txt", boxes)
    with open(folder / "track.csv", "w") as out:
        out.write("frame,x,y,w,h,score,phase\n")
        for index, (box, score, phase) in enumerate(zip(boxes.tolist(), result.scores.tolist(), result.phases)):
            out.write(f"{index + 1},{box[0]:.2f},{box[1]:.2f},{box[2]:.2f},{box[3]:.2f},{score:.5f},{phase}\n")
    if result.num_objects > 1:
        write_object_tracks(folder, clip.to_native(result.object_boxes), result)
    events = [{**event, "frame": event["frame"] + 1} for event in result.events]  # 1-based, as the csv files
    (folder / "events.json").write_text(json.dumps(events, indent=1) + "\n")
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
            result.boxes if result.num_objects == 1 else result.object_boxes,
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


def write_object_tracks(folder: Path, boxes: torch.Tensor, result: TrackResult) -> None:
    """Several objects: ``objects.csv`` (a row per frame and object id) and ``object_<id>.txt`` (OTB text)."""
    with open(folder / "objects.csv", "w") as out:
        out.write("frame,object,x,y,w,h,score,phase\n")
        for index, (row, scores, phases) in enumerate(zip(boxes.tolist(), result.object_scores.tolist(), result.object_phases)):
            for k, (box, score, phase) in enumerate(zip(row, scores, phases)):
                out.write(f"{index + 1},{k},{box[0]:.2f},{box[1]:.2f},{box[2]:.2f},{box[3]:.2f},{score:.5f},{phase}\n")
    for k in range(boxes.shape[1]):
        write_groundtruth(folder / f"object_{k}.txt", boxes[:, k])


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
        if show_progress:
            for event in result.events:
                if event["event"] != "established":
                    print(_describe_event(event), file=sys.stderr)
        metrics = write_results(staging, clip, config, result)
        target = out_root / clip.name
        publish_folder(staging, target)
    except BaseException:
        shutil.rmtree(staging, ignore_errors=True)
        raise
    return target, metrics


def track_stream(config: Config, source: int | str, show_progress: bool = True) -> tuple[Path, dict]:
    """Track a live source (a webcam index or a stream address) frame by frame with the streaming API until
    it ends, ``data.max_frames`` is reached or the user stops it (Ctrl-C): what was tracked is kept. The
    frames are saved as ``input.mp4`` beside the results (so the run can be replayed as a clip)."""
    torch.manual_seed(config.seed)
    stream = CameraStream(source, max_side=config.data.max_side, max_frames=config.data.max_frames)
    tracker = SalientTracker(config)
    out_root = Path(config.output.dir)
    try:
        out_root.mkdir(parents=True, exist_ok=True)
    except OSError as error:
        stream.close()
        raise SaltorchError(f"output.dir: cannot create {out_root} ({error.strerror})") from None
    staging = Path(tempfile.mkdtemp(prefix=f".{stream.name}.partial-", dir=out_root))
    steps, seconds = [], []
    height, width = stream.frame_size
    fps = stream.fps or 25.0
    writer = cv2.VideoWriter(str(staging / "input.mp4"), cv2.VideoWriter_fourcc(*"mp4v"), fps, (width, height))
    try:
        with tqdm(desc=stream.name, unit="frame", disable=not show_progress, leave=False) as bar:
            try:
                for frame in stream:
                    started = time.perf_counter()
                    steps.append(tracker.init(frame) if not steps else tracker.step(frame))
                    seconds.append(time.perf_counter() - started)
                    writer.write(cv2.cvtColor(to_uint8_image(frame), cv2.COLOR_RGB2BGR))
                    for event in steps[-1].events:
                        bar.write(_describe_event(event))
                    bar.update(1)
            except KeyboardInterrupt:
                pass  # stopping a live source is how it ends: keep what was tracked
        writer.release()
        if not steps:
            raise SaltorchError(f"{stream.name}: no frame was tracked")
        clip = open_clip(str(staging / "input.mp4"))
        clip.name = stream.name
        metrics = write_results(staging, clip, config, result_of_steps(steps, seconds))
        target = out_root / stream.name
        publish_folder(staging, target)
    except BaseException:
        writer.release()
        shutil.rmtree(staging, ignore_errors=True)
        raise
    finally:
        stream.close()
    return target, metrics


def _describe_event(event: dict) -> str:
    reason = f" ({event['reason']})" if "reason" in event else ""
    return f"saltorch: frame {event['frame'] + 1}: object {event['object']} {event['event']}{reason}"


def _summary(folder: Path, metrics: dict) -> str:
    def show(key: str, fmt: str, unit: str = "") -> str:
        value = metrics.get(key)
        return "n/a" if value is None else format(value, fmt) + unit

    return (
        f"{metrics['clip']}: {metrics['frames']} frames, AUC {show('auc', '.3f')}, "
        f"precision@20 {show('precision_20', '.3f')}, centre error {show('center_error', '.1f', ' px')}, "
        f"{show('fps', '.1f')} fps -> {folder}"
    )


@command("no result was written")
def main(argv: list[str] | None = None) -> int:
    """Exit 0, 2 for bad input (one line), 130 interrupted."""
    parser = argparse.ArgumentParser(
        prog="python -m saltorch.run",
        description="Track the salient object of a clip (Zhang et al., ACCV 2009) and write its results.",
    )
    parser.add_argument("config", help="YAML config, e.g. configs/default.yaml")
    add_arguments(parser, overrides="config overrides", quiet="no progress bar")
    parser.add_argument(
        "--source",
        help="track a live source instead of data.path: a webcam index (0 = the first camera) or a stream "
        "address; runs until it ends, data.max_frames, or Ctrl-C",
    )
    args = parser.parse_intermixed_args(argv)
    started = time.perf_counter()
    config = load_config(args.config, args.overrides)
    if args.source is not None:
        folder, metrics = track_stream(config, parse_source(args.source), show_progress=not args.quiet)
    else:
        folder, metrics = track_clip(config, show_progress=not args.quiet)
    print(_summary(folder, metrics) + f" ({time.perf_counter() - started:.1f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
