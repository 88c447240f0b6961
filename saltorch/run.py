"""Track one clip and write its results: ``python -m saltorch.run CONFIG [key.sub=value ...]``.

Writes ``<output.dir>/<run name>/``, the run name being ``output.name`` or ``<config file stem>-<clip name>``:
``boxes.txt`` (OTB format), ``track.csv`` (box, score, phase and whether the frame decoded, per frame),
``fusion.csv`` (the feature set and the fusion weight of each map per frame), ``events.json``,
``metrics.json``, ``config.yaml`` (the resolved config), ``overlay.mp4``, and ``curves.png`` (with ground
truth) or ``timeline.png`` (without). Every box in them is in the original frames' pixels, 1-based (the OTB
convention; the CSV columns say ``x_1based``, ``y_1based``).

A finished folder is never replaced unless ``--overwrite`` says so, and a lock beside it keeps two live runs
from writing one folder. The folder appears only when everything in it is written: results go to a hidden
temporary folder that is renamed into place at the end, so a failed, interrupted (Ctrl-C) or terminated
(SIGTERM) run never leaves a result that looks complete, nor the temporary folder.
"""

from __future__ import annotations

import argparse
import collections
import contextlib
import errno
import json
import math
import os
import queue
import shutil
import sys
import tempfile
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import cv2
import numpy as np
import torch
from tqdm import tqdm

from saltorch.config import Config, dump_config, load_config
from saltorch.data import Clip, load_clip, open_clip, read_groundtruth, write_groundtruth
from saltorch.data.groundtruth import one_based_box
from saltorch.data.stream import CameraStream, parse_source
from saltorch.errors import SaltorchError
from saltorch.evaluation.experiment import add_arguments, at_least, command, set_threads
from saltorch.evaluation.metrics import evaluate, precision_curve, success_curve
from saltorch.evaluation.viz import draw_objects, plot_curves, plot_timeline, write_overlay_video
from saltorch.outputs import FolderBusy, folder_lock, publish_folder
from saltorch.tracking.protocol import TrackResult, TrackStep, check_clip_start_box, check_start_box, result_of_steps
from saltorch.tracking.tracker import SalientTracker

__all__ = [
    "MIN_FREE_BYTES",
    "main",
    "parse_box",
    "run_name",
    "track_clip",
    "display_problem",
    "track_stream",
    "write_object_tracks",
    "write_results",
]

MIN_FREE_BYTES = 16 * 2**20  # an output location with less free space is refused before the first frame
# an OSError with one of these while writing the results is the output location's fault, not a bug
_LOCATION_ERRORS = {errno.ENOSPC, errno.EDQUOT, errno.EROFS, errno.EACCES, errno.EPERM}


def run_name(config: Config, config_file: str | None, clip_name: str) -> str:
    """The result folder's name: ``output.name``, else ``<config file stem>-<clip name>`` (the clip name alone
    without a config file), so that two configs run on one clip never share a folder.

    >>> from saltorch.config import load_config
    >>> config = load_config(None)
    >>> run_name(config, "configs/fixed_weights.yaml", "Woman")
    'fixed_weights-Woman'
    >>> config.output.name = "mine"
    >>> run_name(config, "configs/fixed_weights.yaml", "Woman")
    'mine'
    """
    name = config.output.name
    if name:
        if "/" in name or "\\" in name or name.startswith("."):
            raise SaltorchError(f"output.name: got {name!r}, allowed: a folder name (no '/', not starting with '.')")
        return name
    return f"{Path(config_file).stem}-{clip_name}" if config_file else clip_name


def parse_box(text: str) -> list[float]:
    """``--init-box``'s ``x,y,w,h``: four finite numbers (1-based pixels of the original frames, as in a
    ground-truth file). Whether they make a box to start from is :func:`~saltorch.tracking.protocol.check_start_box`'s
    to say, once the frame is known.

    >>> parse_box("11, 21, 30, 40")
    [11.0, 21.0, 30.0, 40.0]
    """
    try:
        values = [float(v) for v in text.split(",")]
    except ValueError:
        values = []
    if len(values) != 4 or not all(math.isfinite(v) for v in values):
        raise SaltorchError(f"--init-box: got {text!r}, allowed: x,y,w,h (1-based pixels of the original frames)")
    return values


def _start_box(box: list[float], native_size: tuple[int, int], scale: tuple[float, float]) -> torch.Tensor:
    """``--init-box`` (1-based original pixels) as the tracker's ``(4,)`` box in 0-based working pixels.

    Raises:
        BadStartBox: a box no tracker can start from (:func:`~saltorch.tracking.protocol.check_start_box`).
    """
    x, y, w, h = box
    check_start_box([x - 1, y - 1, w, h], native_size, "--init-box")
    sx, sy = scale
    return torch.tensor([(x - 1) * sx, (y - 1) * sy, w * sx, h * sy], dtype=torch.float32)


@contextlib.contextmanager
def _result_folder(config: Config, name: str, overwrite: bool) -> Iterator[tuple[Path, Path]]:
    """Lock ``<output.dir>/<name>``, check the location can take a result, and yield ``(staging, target)``:
    the hidden folder to write in and where :func:`publish_folder` puts it. Every check comes before the first
    frame; the staging folder and the lock go however the block ends."""
    out_root = Path(config.output.dir)
    target = out_root / name
    try:
        out_root.mkdir(parents=True, exist_ok=True)
    except OSError as error:
        raise SaltorchError(f"output.dir: cannot create {out_root} ({error.strerror})") from None
    with contextlib.ExitStack() as stack:
        try:
            stack.enter_context(folder_lock(target))
        except FolderBusy:
            raise SaltorchError(
                f"{target}: another run is writing this result folder now; wait for it, or set output.name"
            ) from None
        except OSError as error:
            raise SaltorchError(f"output.dir: cannot write to {out_root} ({error.strerror})") from None
        if target.exists() and not overwrite:
            raise SaltorchError(
                f"{target}: a finished result is there; --overwrite replaces it, output.name=... writes another"
            )
        free = shutil.disk_usage(out_root).free
        if free < MIN_FREE_BYTES:
            raise SaltorchError(
                f"output.dir: {out_root} has {free / 2**20:.1f} MiB free; a result needs {MIN_FREE_BYTES // 2**20} MiB"
            )
        try:
            staging = Path(tempfile.mkdtemp(prefix=f".{name}.partial-", dir=out_root))
        except OSError as error:
            raise SaltorchError(f"output.dir: cannot write to {out_root} ({error.strerror})") from None
        try:
            yield staging, target
        except OSError as error:
            if error.errno in _LOCATION_ERRORS:
                raise SaltorchError(
                    f"output.dir: writing the results to {out_root} failed ({error.strerror}); nothing was kept"
                ) from None
            raise
        finally:
            shutil.rmtree(staging, ignore_errors=True)  # published: already gone


class _MapWriter:
    """Stands in for a tracker's ``fuse`` and writes each fused map it returns as ``<folder>/<frame>.png``
    (8-bit grey, resized to the original frames): an observer only, the track is the same without it."""

    def __init__(self, tracker: SalientTracker, folder: Path, native_size: tuple[int, int], clip: Clip | None = None):
        self.fuse, self.folder, self.native_size, self.clip, self.count = tracker.fuse, folder, native_size, clip, 0
        folder.mkdir()
        tracker.fuse = self  # the instance attribute shadows the method

    def __call__(self, analysis, previous_box):
        fused, feature_set, weights = self.fuse(analysis, previous_box)
        frame = self.count if self.clip is None else _clip_index(self.clip, self.count)
        self.count += 1
        image = (fused[0, 0].detach().clamp(0, 1) * 255).round().byte().cpu().numpy()
        height, width = self.native_size
        if image.shape != (height, width):
            image = cv2.resize(image, (width, height), interpolation=cv2.INTER_LINEAR)
        path = self.folder / f"{frame + 1:04d}.png"
        if not cv2.imwrite(str(path), image):
            raise OSError(errno.EIO, "cannot write the map", str(path))
        return fused, feature_set, weights


def _clip_index(clip: Clip, tracked: int) -> int:
    """The clip's frame index of the ``tracked``-th frame the tracker saw (they differ after skipped frames)."""
    for index in sorted(i for i, s in clip.bad_frames.items() if s == "skipped"):
        if index > tracked:
            break
        tracked += 1
    return tracked


def _frame_status(clip: Clip, tracked: int) -> list[str]:
    """Per clip frame: ``ok``, ``held`` or ``skipped`` (``data.on_bad_frame``)."""
    bad = clip.bad_frames
    total = tracked + sum(1 for s in bad.values() if s == "skipped")
    return [bad.get(index, "ok") for index in range(total)]


def _with_skipped(result: TrackResult, status: list[str]) -> TrackResult:
    """``result`` with a row for every skipped frame: the box and phase of the frame before, a NaN score, no
    fusion weights, feature set ``skipped`` (so that every file keeps one line per clip frame)."""
    if "skipped" not in status:
        return result
    rows, row = [], -1
    for state in status:
        row += state != "skipped"
        rows.append(max(row, 0))
    tracked = [index for index, state in enumerate(status) if state != "skipped"]
    skipped = torch.tensor([state == "skipped" for state in status])
    take = torch.tensor(rows)
    scores, object_scores = result.scores[take].clone(), result.object_scores[take].clone()
    scores[skipped], object_scores[skipped] = math.nan, math.nan
    return TrackResult(
        boxes=result.boxes[take],
        scores=scores,
        phases=[result.phases[r] for r in rows],
        seconds=[0.0 if s == "skipped" else result.seconds[r] for r, s in zip(rows, status)],
        feature_sets=[("skipped" if s == "skipped" else result.feature_sets[r]) for r, s in zip(rows, status)],
        weights=[({} if s == "skipped" else result.weights[r]) for r, s in zip(rows, status)],
        events=[{**event, "frame": tracked[event["frame"]]} for event in result.events],
        object_boxes=result.object_boxes[take],
        object_scores=object_scores,
        object_phases=[result.object_phases[r] for r in rows],
    )


def _native_event(clip: Clip, event: dict) -> dict:
    """An event as written: 1-based frame, its box (if any) 1-based in the original frames' pixels."""
    written = {**event, "frame": event["frame"] + 1}
    if "box" in event:
        x, y, w, h = clip.to_native(torch.tensor(event["box"], dtype=torch.float64)).tolist()
        written["box"] = [round(x + 1, 2), round(y + 1, 2), round(w, 2), round(h, 2)]
    return written


def write_results(folder: Path, clip: Clip, config: Config, result: TrackResult) -> dict:
    """Write every result file of one tracked clip into ``folder`` (which must exist); returns the metrics.

    ``result`` is the tracker's, in ``clip``'s working pixels, a row per frame it saw; every file gets a row
    per clip frame (a skipped frame, ``data.on_bad_frame: skip``, repeats the box before it) and every box
    in the original frames' pixels, 1-based: ``boxes.txt``, the ``x_1based``, ``y_1based``, ``w``, ``h``
    columns of ``track.csv`` and ``objects.csv``, the events' ``box``. Frames are 1-based too."""
    status = _frame_status(clip, len(result.boxes))
    seen = result  # what the tracker saw, drawn on the frames it saw
    result = _with_skipped(result, status)
    groundtruth = clip.native_groundtruth
    write_groundtruth(folder / "boxes.txt", clip.to_native(result.boxes))
    # the scores are of the boxes as written (6 significant digits), read back: rescoring boxes.txt (or
    # track.csv, written alike) gives metrics.json's numbers exactly, as saltorch.evaluate's do; scored unrounded,
    # a small box's IoU could sit on the other side of a threshold than its written one (track.csv, then at 2
    # decimals, rescored uavdt_S1001's 7x6 px track 0.0001 AUC off)
    boxes = torch.from_numpy(read_groundtruth(folder / "boxes.txt"))
    with open(folder / "track.csv", "w") as out:
        out.write("frame,x_1based,y_1based,w,h,score,phase,frame_status\n")
        rows = zip(boxes.tolist(), result.scores.tolist(), result.phases, status)
        for index, (box, score, phase, state) in enumerate(rows):
            out.write(f"{index + 1},{','.join(one_based_box(box))},{score:.5f},{phase},{state}\n")
    if result.num_objects > 1:
        write_object_tracks(folder, clip.to_native(result.object_boxes), result)
    events = [_native_event(clip, event) for event in result.events]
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
        # boxes are drawn on the working-size frames the tracker saw (a skipped frame is not in the video)
        shown = clip.groundtruth
        if shown is not None and len(shown) != len(seen.boxes):
            shown = shown[[index for index, state in enumerate(status) if state != "skipped"]]
        write_overlay_video(
            folder / "overlay.mp4",
            clip.frames(),
            seen.boxes if seen.num_objects == 1 else seen.object_boxes,
            shown,
            fps=getattr(clip, "fps", None) or 25.0,
            labels=seen.phases,
        )
    if config.output.plots:
        if groundtruth is not None:
            success, precision = success_curve(boxes, groundtruth), precision_curve(boxes, groundtruth)
            plot_curves(folder / "curves.png", success, precision, title=clip.name)
        else:  # no ground truth, no curves: the score and the phase over time
            plot_timeline(folder / "timeline.png", result.scores.tolist(), result.phases, title=clip.name)
    return metrics


def write_object_tracks(folder: Path, boxes: torch.Tensor, result: TrackResult) -> None:
    """Several objects: ``objects.csv`` (a row per frame and object id) and ``object_<id>.txt`` (OTB text);
    ``boxes`` ``(T, K, 4)`` 0-based in the original pixels, written 1-based."""
    with open(folder / "objects.csv", "w") as out:
        out.write("frame,object,x_1based,y_1based,w,h,score,phase\n")
        for index, (row, scores, phases) in enumerate(zip(boxes.tolist(), result.object_scores.tolist(), result.object_phases)):
            for k, (box, score, phase) in enumerate(zip(row, scores, phases)):
                out.write(f"{index + 1},{k},{','.join(one_based_box(box))},{score:.5f},{phase}\n")
    for k in range(boxes.shape[1]):
        write_groundtruth(folder / f"object_{k}.txt", boxes[:, k])


def track_clip(
    config: Config,
    show_progress: bool = True,
    *,
    config_file: str | None = None,
    overwrite: bool = False,
    init_box: list[float] | None = None,
    save_maps: bool = False,
) -> tuple[Path, dict]:
    """Track the clip of ``config`` and write its result folder; returns the folder and the metrics.

    Args:
        config_file: the config's file, whose stem starts the folder's name (:func:`run_name`).
        overwrite: replace a finished folder of the same name (else refused with a :class:`SaltorchError`).
        init_box: ``x,y,w,h`` in 1-based original pixels to start from instead of ``tracker.init``.
        save_maps: also write each frame's fused map as ``maps/<frame>.png``.
    """
    torch.manual_seed(config.seed)
    set_threads(config.threads)  # OpenCV's pool too (the tracker sets torch's again: the same count)
    clip = load_clip(config.data, seed=config.seed)
    tracker = SalientTracker(config)
    if init_box is None:
        start = tracker.initial_box(clip)
        if start is not None:  # frame 1's ground truth: refused naming its file and line
            check_clip_start_box(clip)
    else:
        start = _start_box(init_box, clip.native_size, clip.scale)
    with _result_folder(config, run_name(config, config_file, clip.name), overwrite) as (staging, target):
        if save_maps:
            _MapWriter(tracker, staging / "maps", clip.native_size, clip)
        with tqdm(total=len(clip), desc=clip.name, unit="frame", disable=not show_progress, leave=False) as bar:
            result = tracker.run(clip, start, progress=lambda done: bar.update(done - bar.n))
        if show_progress:
            for event in _with_skipped(result, _frame_status(clip, len(result.boxes))).events:
                if event["event"] != "established":
                    print(_describe_event(event), file=sys.stderr)
        metrics = write_results(staging, clip, config, result)
        publish_folder(staging, target, replace=overwrite)
    return target, metrics


def track_stream(
    config: Config,
    source: int | str,
    show_progress: bool = True,
    *,
    config_file: str | None = None,
    overwrite: bool = False,
    init_box: list[float] | None = None,
    save_maps: bool = False,
    show: bool = False,
) -> tuple[Path, dict]:
    """Track a live source (a webcam index or a stream address) frame by frame with the streaming API until
    it ends, ``data.max_frames`` is reached or the user stops it (Ctrl-C, or SIGTERM): what was tracked is
    kept. The frames are saved as read (original size) as ``input.mp4`` beside the results, so the run can be
    replayed as a clip and its boxes are in the original pixels. The other arguments are
    :func:`track_clip`'s; a live source has no ground truth, so it starts from ``init_box`` or the detection.
    ``show`` shows each frame with every object's box in a window (check :func:`display_problem` first); q or
    Esc in it ends the run as Ctrl-C does."""
    torch.manual_seed(config.seed)
    set_threads(config.threads)  # OpenCV's pool too: the source's decoding and the tracker's OpenCV calls
    stream = CameraStream(source, max_side=config.data.max_side, max_frames=config.data.max_frames)
    try:
        tracker = SalientTracker(config)
        start = None if init_box is None else _start_box(init_box, stream.native_size, stream.scale)
        with _result_folder(config, run_name(config, config_file, stream.name), overwrite) as (staging, target):
            if save_maps:
                _MapWriter(tracker, staging / "maps", stream.native_size)
            steps, seconds = [], []
            height, width = stream.native_size
            fps = stream.fps or 25.0
            writer = cv2.VideoWriter(str(staging / "input.mp4"), cv2.VideoWriter_fourcc(*"mp4v"), fps, (width, height))
            window = _Window(stream.scale) if show else None
            try:
                with tqdm(desc=stream.name, unit="frame", disable=not show_progress, leave=False) as bar:
                    try:
                        for step, elapsed, native in _stream_steps(tracker, stream, start):
                            steps.append(step)
                            seconds.append(elapsed)
                            writer.write(native)
                            for event in step.events:
                                bar.write(_describe_event(event))
                            bar.update(1)
                            if window is not None and not window.show(native, step):
                                break  # closed with q or Esc: the end of the run, as Ctrl-C
                    except KeyboardInterrupt:
                        pass  # stopping a live source is how it ends: keep what was tracked
            finally:
                writer.release()
                if window is not None:
                    window.close()
            if not steps:
                raise SaltorchError(f"{stream.name}: no frame was tracked")
            clip = open_clip(str(staging / "input.mp4"), max_side=config.data.max_side)
            clip.name = stream.name
            if len(clip) != len(steps) or clip.frame_size != stream.frame_size:
                raise RuntimeError(f"input.mp4 has {len(clip)} frames of {clip.frame_size}, not {len(steps)} of "
                                   f"{stream.frame_size}")
            metrics = write_results(staging, clip, config, result_of_steps(steps, seconds))
            publish_folder(staging, target, replace=overwrite)
    finally:
        stream.close()
    return target, metrics


def _stream_steps(tracker: SalientTracker, stream: CameraStream,
                  start: torch.Tensor | None) -> Iterator[tuple[TrackStep, float, np.ndarray]]:
    """Track ``stream`` as the batch run tracks a clip: yield ``(step, seconds, native frame)`` per frame, in
    order.

    The source is read in a thread of its own (OpenCV decodes without the GIL) into batches of
    ``tracker.batch_frames`` frames, which :meth:`SalientTracker.track_batches` maps in a second thread while
    it filters the batch before: the same batches as the clip's, so a video given as ``--source`` gets the
    boxes and the fps of its batch run. A frame's box comes once the next batch is read (a latency of up to
    two batches; ``tracker.batch_frames=1``: one frame). While the tracker is behind, at most two batches wait;
    a camera then drops frames as it does for a slow reader. ``seconds`` are the tracker's (reading the source
    is not counted); the native frame is ``(H, W, 3)`` uint8 BGR as read.
    """
    reader = _SourceReader(stream, tracker.config.tracker.batch_frames)
    try:
        for step, elapsed in tracker.track_batches(reader.batches(), start):
            yield step, elapsed, reader.natives.popleft()
    finally:
        reader.stop()


class _SourceReader:
    """A thread reading ``stream`` ahead into a bounded queue: ``batches()`` stacks its frames ``batch`` at a
    time (the last batch may be shorter) and keeps each frame's native image in ``natives``, in order."""

    _END = object()

    def __init__(self, stream: CameraStream, batch: int) -> None:
        self.stream, self.batch = stream, batch
        self.natives: collections.deque[np.ndarray] = collections.deque()
        self._queue: queue.Queue = queue.Queue(maxsize=2 * batch)
        self._stopping = threading.Event()
        self._thread = threading.Thread(target=self._read, name="source", daemon=True)
        self._thread.start()

    def _read(self) -> None:
        try:
            for frame in self.stream:
                if not self._put((frame, self.stream.native_frame)):
                    return
        except BaseException as error:  # noqa: BLE001 - raised again in the tracking thread, where it is handled
            self._put(error)
            return
        self._put(self._END)

    def _put(self, item) -> bool:
        while not self._stopping.is_set():
            try:
                self._queue.put(item, timeout=0.1)
                return True
            except queue.Full:
                continue
        return False

    def _get(self):
        item = self._queue.get()
        if isinstance(item, BaseException):
            raise item
        return item

    def batches(self) -> Iterator[torch.Tensor]:
        ended = False
        while not ended:
            frames = []
            while len(frames) < self.batch:
                item = self._get()
                if item is self._END:
                    ended = True
                    break
                frame, native = item
                frames.append(frame)
                self.natives.append(native)
            if frames:
                yield torch.stack(frames)

    def stop(self) -> None:
        """End the reading (the caller closes the source: :func:`track_stream` does)."""
        self._stopping.set()
        self._thread.join(timeout=5.0)  # a camera's read returns within its own timeout


def display_problem() -> str | None:
    """Why ``--show`` cannot open a window here, in one line; None when it can: OpenCV built with a GUI back end
    (the headless build saltorch installs has none) and, on Linux, a display to open it on."""
    gui = next((line.split(":", 1)[1].strip() for line in cv2.getBuildInformation().splitlines()
                if line.strip().startswith("GUI:")), "")
    if gui.upper() in ("", "NONE"):
        return ("--show: this OpenCV has no window support (GUI: NONE, the headless build); install "
                "opencv-contrib-python in place of opencv-contrib-python-headless to show the track, or leave "
                "--show out (the result keeps input.mp4 and overlay.mp4)")
    if sys.platform.startswith("linux") and not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
        return "--show: no display to open a window on (neither DISPLAY nor WAYLAND_DISPLAY is set)"
    return None


class _Window:
    """``--show``: each frame as read (original size) with every object's box, in one OpenCV window."""

    NAME = "saltorch (q or Esc ends the run)"

    def __init__(self, scale: tuple[float, float]) -> None:
        sx, sy = scale
        self._to_native = torch.tensor([sx, sy, sx, sy], dtype=torch.float64)

    def show(self, native: np.ndarray, step: TrackStep) -> bool:
        """Show ``native`` ``(H, W, 3)`` BGR with ``step``'s boxes; False once the user pressed q or Esc."""
        boxes = (step.box.reshape(1, 4) if step.boxes is None else step.boxes).double() / self._to_native
        rgb = np.ascontiguousarray(native[..., ::-1])  # draw_objects draws in RGB
        draw_objects(rgb, boxes)
        cv2.imshow(self.NAME, np.ascontiguousarray(rgb[..., ::-1]))
        return cv2.waitKey(1) & 0xFF not in (ord("q"), 27)

    def close(self) -> None:
        cv2.destroyWindow(self.NAME)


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
    """Exit 0, 2 for bad input (one line), 130 interrupted, 143 terminated (SIGTERM)."""
    parser = argparse.ArgumentParser(
        prog="python -m saltorch.run",
        description="Track the salient object of a clip (Zhang et al., ACCV 2009) and write its results.",
    )
    parser.add_argument("config", help="a named config (default, target_aware, ...: saltorch.config.named_configs) "
                                       "or a YAML file, e.g. configs/default.yaml")
    add_arguments(parser, overrides="config overrides", quiet="no progress bar",
                  threads="torch and OpenCV threads: the override threads=N, recorded in config.yaml (default: the "
                          "config's threads, 2 in default.yaml)")
    parser.add_argument(
        "--source",
        help="track a live source instead of data.path: a webcam index (0 = the first camera) or a stream "
        "address; runs until it ends, data.max_frames, or Ctrl-C",
    )
    parser.add_argument(
        "--init-box", metavar="X,Y,W,H",
        help="start from this box (1-based pixels of the original frames, as in a ground-truth file) instead of "
        "tracker.init: how a live source starts from a chosen object",
    )
    parser.add_argument("--overwrite", action="store_true",
                        help="replace a finished result folder of the same name (refused otherwise)")
    parser.add_argument("--save-maps", action="store_true",
                        help="also write each frame's fused saliency map as maps/NNNN.png (original size)")
    parser.add_argument("--show", action="store_true",
                        help="with --source: show each frame and its boxes in a window (q or Esc ends the run); "
                             "needs an OpenCV with window support and a display")
    args = parser.parse_intermixed_args(argv)
    started = time.perf_counter()
    init_box = None if args.init_box is None else parse_box(args.init_box)
    at_least(args.threads, 1, "--threads")
    # the normal override, last so that it wins: the count is part of the config (the boxes depend on it)
    threads = [] if args.threads is None else [f"threads={args.threads}"]
    config = load_config(args.config, [*args.overrides, *threads])
    options = dict(show_progress=not args.quiet, config_file=args.config, overwrite=args.overwrite,
                   init_box=init_box, save_maps=args.save_maps)
    # SIGTERM reaches here as experiment.Terminated, a KeyboardInterrupt: the staging folder and the lock go as
    # on Ctrl-C, and run_command ends with exit 143
    if args.show and args.source is None:
        raise SaltorchError("--show: shows a live run (--source); a clip's track is in its overlay.mp4")
    if args.show and display_problem():
        raise SaltorchError(display_problem())
    if args.source is not None:
        for warning in _source_warnings(config, init_box):
            print(f"saltorch: warning: {warning}", file=sys.stderr)
        folder, metrics = track_stream(config, parse_source(args.source), show=args.show, **options)
    else:
        folder, metrics = track_clip(config, **options)
    print(_summary(folder, metrics) + f" ({time.perf_counter() - started:.1f} s)")
    return 0


def _source_warnings(config: Config, init_box: list[float] | None) -> list[str]:
    """What ``--source`` ignores in the config, one line each (a live source has no ground truth)."""
    warnings = []
    if config.tracker.init == "groundtruth" and init_box is None:
        warnings.append("--source has no ground truth: tracker.init=groundtruth is ignored and the track starts "
                        "from the detection; give --init-box x,y,w,h to start from a box")
    if config.data.groundtruth:
        warnings.append(f"--source: data.groundtruth={config.data.groundtruth} is ignored (a live source is not "
                        "scored)")
    return warnings


if __name__ == "__main__":
    sys.exit(main())
