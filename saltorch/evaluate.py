"""Several trackers on a folder of annotated clips, scored the OTB way.

    python -m saltorch.evaluate (--clips DIR[,DIR...] | --clip-list FILE) --trackers saltorch,camshift,kcf
                                --out DIR [--config YAML] [--max-frames N] [--workers W] [--job-timeout SECONDS]
                                [--threads N] [--backend local|ray] [--ray-address ADDR] [--results NAME=DIR ...]
                                [--overwrite] [key.sub=value ...]

``--clips`` takes a folder of clip folders or a clip folder, several comma-separated; ``--clip-list`` a text
file of clip folders, one a line (relative to the file's folder, or absolute).

A tracker is a name of the registry :data:`saltorch.trackers.TRACKERS` (``saltorch``: the defaults, or
``--config``; the comparison trackers), the path of a saltorch config YAML (saltorch with that config, named
by its file stem), or a user's class as ``pkg.module:Class`` (importable; it follows
:class:`saltorch.protocol.Tracker`; built with the config when its constructor's first parameter is named
``config``, else with no arguments; named ``pkg.module.Class``). The evaluation knows trackers only through
that protocol. The ``key.sub=value`` overrides apply to every saltorch config; its ``data.max_side`` sets the
working size of every tracker. Every tracker starts from the clip's first ground-truth box (the config it is
given says ``tracker.init: groundtruth``); on a clip without one it gets ``init(frame, None)`` (and
``tracker.init: saliency``): saltorch starts from its own detection and its track is not scored, and a
tracker that cannot find the object itself (it raises :class:`~saltorch.protocol.StartBoxRequired`, as the
comparison trackers do) is not run there.

Out, per job (one tracker on one clip): ``<out>/<tracker>/<clip>.txt`` (the boxes, OTB text in the original
frames' pixels) and ``<clip>.json`` (seconds per frame and what made the track), the latter written last, so a
job counts as finished only when both are whole; a rerun skips finished jobs and redoes the rest (also those
made with another config). At the end: ``summary.csv`` (``tracker,clip,auc,precision_20,center_error,fps``,
cells empty where no score is possible), ``summary.md`` (means per tracker, the per-clip table, notes),
``errors.csv`` (jobs that raised) and the OTB ``success.png`` and ``precision.png``. A job that raises is
recorded and the others go on; the run then exits 1 naming the failed jobs. ``--job-timeout`` stops a job
that runs longer (each job then runs in a process of its own) and records it as failed; a comparison tracker
whose start box is under its ``min_box_side`` (:mod:`saltorch.baselines`) is skipped, with a line saying so.

Threads: a saltorch config's job runs at the config's ``threads`` (its boxes depend on the count: PyTorch's
bilinear resizing rounds differently at each), whatever ``--workers``, with a warning when the workers' threads
together exceed the cores; a comparison tracker's job at ``max(1, cores // workers)``, torch and OpenCV
(their boxes do not depend on it). ``--threads N`` sets every job's count (for a saltorch config: the override
``threads=N``, a config of its own). Each job's count is in its ``<clip>.json`` and in ``summary.md``.

The means (``summary.md``, the plots) are over the clips every tracker scored, their count in every table and
title; the clips left out are listed with the reason (a comparison tracker cannot start where saltorch starts
from its own detection, so such a clip is never in the means). Where clips' ``meta.json`` list OTB
``attributes``: ``attributes.csv``, ``attributes.md`` and ``attributes.png``, the mean success per attribute
over the common clips that have it. ``--results NAME=DIR`` scores another tracker's saved boxes,
``DIR/<clip>.txt`` in OTB text (1-based original pixels, the format this tool writes), in the same tables.

One output folder, one run, one config per tracker: a run holds ``<out>/.saltorch.lock`` while it works (a
second live run on the same ``--out`` stops with one line, exit 2), checks before the first job that every file
it writes can be written (one line, exit 2, when not), and stops when a tracker's folder holds results of
another config or ``--max-frames`` of that tracker (``--overwrite`` replaces them; or give that config its own
name: a config YAML in ``--trackers`` is named by its stem). SIGTERM, like Ctrl-C, ends every worker process,
keeps the finished jobs and leaves no half-written file.
"""

from __future__ import annotations

import argparse
import contextlib
import csv
import dataclasses
import hashlib
import io
import json
import math
import multiprocessing
import multiprocessing.connection
import pickle
import sys
import time
import traceback
from collections.abc import Hashable, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass, field
from pathlib import Path

import torch
from tqdm import tqdm

from saltorch.config import Config, dump_config, load_config
from saltorch.data import Clip, open_clip, read_groundtruth, write_groundtruth
from saltorch.data.datasets import LAYOUT_SUMMARY, detect_layout, find_sequences
from saltorch.errors import SaltorchError
from saltorch.experiment import (
    REQUIRED,
    RESUMES,
    add_arguments,
    at_least,
    available_cores,
    command,
    report_failures,
    set_threads,
    threads_per_worker,
)
from saltorch.metrics import evaluate, precision_curve, success_curve
from saltorch.outputs import FolderBusy, file_lock, write_text
from saltorch.protocol import BadStartBox, StartBoxRequired, check_clip_start_box
from saltorch.trackers import (
    SALTORCH,
    TRACKERS,
    build_tracker,
    is_user_tracker,
    run_tracker,
    takes_config,
    tracker_factory,
)
from saltorch.viz import plot_precision_comparison, plot_success_comparison

__all__ = [
    "BACKENDS",
    "FAILED",
    "SCORED",
    "SKIPPED",
    "SUMMARY_COLUMNS",
    "UNSCORED",
    "Job",
    "Row",
    "TrackerSpec",
    "build_parser",
    "errors_csv",
    "evaluate_from_args",
    "evaluate_trackers",
    "find_clips",
    "is_finished",
    "main",
    "open_job_clip",
    "oversubscription",
    "plan_jobs",
    "report",
    "resolve_tracker",
    "resolve_trackers",
    "run_job",
    "run_job_groups",
    "run_jobs",
    "score_job",
    "skip_lines",
    "start_box",
    "summarise",
    "summary_csv",
    "summary_markdown",
    "track",
    "tracker_means",
    "with_threads",
]

BACKENDS = ("local", "ray")
THREADS = ("torch and OpenCV threads of every job; in a saltorch config the override threads=N (default: each "
           "config's threads, and max(1, cores // workers) for the comparison trackers)")
SUMMARY_COLUMNS = ("tracker", "clip", "auc", "precision_20", "center_error", "fps")

# Row.status: scored; tracked but no ground truth to score against; not run (a comparison tracker without a
# start box); raised
SCORED, UNSCORED, SKIPPED, FAILED = "scored", "unscored", "skipped", "failed"


# -- trackers and jobs ------------------------------------------------------------------------------------


@dataclass(frozen=True)
class TrackerSpec:
    """A tracker to evaluate: ``name`` (its folder and its name in tables), ``factory`` (a key of
    :data:`~saltorch.trackers.TRACKERS` or a user's ``pkg.module:Class``) and ``config_path``, the config YAML
    it is given (``None``: the run's config)."""

    name: str
    factory: str = SALTORCH
    config_path: str | None = None


def resolve_tracker(spec: str | TrackerSpec) -> TrackerSpec:
    """The tracker a ``--trackers`` item names: a registry name, a saltorch config YAML, or ``pkg.module:Class``
    (imported and checked here, so a bad one stops the run before anything is tracked).

    Raises:
        SaltorchError: the item is none of these (the message lists the valid names), names a YAML file that
            does not exist, or a class that does not import or lacks ``init`` or ``step``.
    """
    if isinstance(spec, TrackerSpec):
        return spec
    text = str(spec).strip()
    if text in TRACKERS:
        return TrackerSpec(text, factory=text)
    if is_user_tracker(text):
        tracker_factory(text)
        return TrackerSpec(text.replace(":", "."), factory=text)
    path = Path(text).expanduser()
    if path.suffix.lower() in (".yaml", ".yml"):
        if not path.is_file():
            raise SaltorchError(f"--trackers: {text}: config file does not exist")
        return TrackerSpec(path.stem, config_path=str(path))
    raise SaltorchError(
        f"--trackers: unknown tracker {text!r}, allowed: {', '.join(TRACKERS)}, "
        "a class as pkg.module:Class or the path of a saltorch config YAML"
    )


def resolve_trackers(specs: str | Sequence[str | TrackerSpec]) -> list[TrackerSpec]:
    """:func:`resolve_tracker` of each item of a comma-separated string or a list; names must be unique."""
    if isinstance(specs, str):
        specs = [item for item in specs.split(",") if item.strip()]
    trackers = [resolve_tracker(spec) for spec in specs]
    if not trackers:
        raise SaltorchError("--trackers: no tracker given")
    names = [tracker.name for tracker in trackers]
    twice = sorted({name for name in names if names.count(name) > 1})
    if twice:
        raise SaltorchError(f"--trackers: two trackers are named {twice[0]!r} (a config file's stem is its name)")
    return trackers


def find_clips(clips_dir: str | Path | Sequence[str | Path] | None = None,
               clip_list: str | Path | None = None) -> list[Path]:
    """The clip folders to evaluate: sequences of any layout :mod:`saltorch.data.datasets` detects (OTB, GOT-10k,
    LaSOT, VOT, TrackingNet).

    Args:
        clips_dir: a dataset root (its sequences, :func:`~saltorch.data.datasets.find_sequences`: in natural name
            order, hidden folders left out) or a clip folder itself; several as a list or a comma-separated string
            (``--clips A,B``), in that order.
        clip_list: a text file of clip folders, one a line (relative to the file's folder, or absolute; blank
            lines and lines starting with ``#`` are left out), in that order (``--clip-list FILE``).

    Raises:
        SaltorchError: neither or both given, a folder missing, not a folder or holding no clip folder, a line
            of the list that is not a clip folder, or two clips of one name (results are named by the clip).
    """
    if (clips_dir is None) == (clip_list is None):
        raise SaltorchError("--clips or --clip-list: give one of them (a folder of clip folders, or a list file)")
    if clip_list is not None:
        folders = _read_clip_list(Path(clip_list))
    else:
        items = clips_dir
        if isinstance(items, (str, Path)):
            text = str(items)
            items = [text] if Path(text).exists() or "," not in text else [i for i in text.split(",") if i.strip()]
        folders = [folder for item in items for folder in _find_clips_in(Path(str(item).strip()))]
    folders = list(dict.fromkeys(folders))
    names: dict[str, Path] = {}
    for folder in folders:
        if folder.name in names:
            raise SaltorchError(f"--clips: two clips are named {folder.name!r} ({names[folder.name]}, {folder}); "
                                "results are named by the clip folder's name")
        names[folder.name] = folder
    return folders


def _read_clip_list(path: Path) -> list[Path]:
    try:
        lines = path.read_text().splitlines()
    except FileNotFoundError:
        raise SaltorchError(f"--clip-list {path}: does not exist") from None
    except (OSError, UnicodeDecodeError) as error:
        raise SaltorchError(f"--clip-list {path}: cannot read it ({getattr(error, 'strerror', None) or error})") from None
    folders = []
    for number, line in enumerate(lines, 1):
        line = line.strip()
        if not line or line.startswith("#"):
            continue
        folder = Path(line).expanduser()
        folder = folder if folder.is_absolute() else path.parent / folder
        if detect_layout(folder) is None:
            raise SaltorchError(f"--clip-list {path}: line {number}: {line} is not a clip folder (it matches no "
                                f"layout: {LAYOUT_SUMMARY})")
        folders.append(folder)
    if not folders:
        raise SaltorchError(f"--clip-list {path}: lists no clip folder")
    return folders


def _find_clips_in(root: Path) -> list[Path]:
    if not root.exists():
        raise SaltorchError(f"--clips {root}: does not exist")
    if not root.is_dir():
        raise SaltorchError(f"--clips {root}: not a folder")
    folders = find_sequences(root)
    if not folders:
        raise SaltorchError(f"--clips {root}: no clip folders in it (a sequence or a dataset root of one of the "
                            f"layouts: {LAYOUT_SUMMARY})")
    return folders


@dataclass(frozen=True)
class Job:
    """One tracker on one clip; picklable, so it can go to a worker process or a Ray task.

    ``factory`` builds the tracker (see :func:`saltorch.trackers.build_tracker`) from ``config`` (``tracker.init``
    forced to ``groundtruth``); of a tracker built without the config only ``data.max_side`` counts. Results go
    to ``<result>.txt`` and ``<result>.json``.

    ``threads`` is the torch and OpenCV thread count of a tracker built without the config (None: chosen by
    :func:`run_jobs` from the cores and the workers); a tracker built with the config runs at ``config.threads``
    (its boxes depend on the count, so it is part of the config): see :attr:`thread_count`.
    """

    tracker: str
    clip: str
    clip_path: str
    result: str
    config: Config
    factory: str = SALTORCH
    max_frames: int | None = None
    threads: int | None = None

    @property
    def thread_count(self) -> int:
        """The threads this job tracks at: ``config.threads`` for a tracker built with the config, else
        ``threads`` (None: every core this process may use)."""
        if takes_config(tracker_factory(self.factory)):
            return self.config.threads
        return self.threads if self.threads is not None else available_cores()

    @property
    def boxes_path(self) -> Path:
        return Path(self.result + ".txt")

    @property
    def record_path(self) -> Path:
        return Path(self.result + ".json")

    @property
    def error_path(self) -> Path:
        return Path(self.result + ".error.txt")

    @property
    def fingerprint(self) -> str:
        """What makes the track: a result written under another fingerprint is not this job's."""
        what = {"tracker": self.tracker, "factory": self.factory, "max_frames": self.max_frames}
        if takes_config(tracker_factory(self.factory)):
            what["config"] = dump_config(self.config)
        else:
            what["max_side"] = self.config.data.max_side
        return hashlib.sha256(json.dumps(what, sort_keys=True).encode()).hexdigest()[:16]


def _with_init(config: Config, init: str) -> Config:
    return dataclasses.replace(config, tracker=dataclasses.replace(config.tracker, init=init))


def plan_jobs(
    clip_folders: Sequence[str | Path],
    trackers: Sequence[str | TrackerSpec],
    out: str | Path,
    config: str | Path | None = None,
    overrides: Sequence[str] = (),
    max_frames: int | None = None,
    threads: int | None = None,
) -> list[Job]:
    """Every (tracker, clip) job, tracker-major. Each saltorch config is loaded (and so checked) here.

    Args:
        clip_folders: the clips (see :func:`find_clips`).
        trackers: names or specs (see :func:`resolve_tracker`).
        out: results go to ``<out>/<tracker>/<clip>.*``.
        config: the config YAML of every tracker without one of its own (and the working size); None: defaults.
        overrides: ``key.sub=value`` applied to every saltorch config.
        max_frames: track only the first frames of each clip.
        threads: ``--threads``: every job's thread count; in a saltorch config it is the override ``threads=N``
            (after ``overrides``: it wins), so it is part of the config and of the job's fingerprint. None: each
            config's ``threads``, and :func:`run_jobs`'s choice for trackers built without the config.

    Raises:
        ConfigError: a config that does not load, naming the file and the key.
    """
    if max_frames is not None and max_frames < 1:
        raise SaltorchError(f"--max-frames: got {max_frames}, allowed: an integer >= 1")
    at_least(threads, 1, "--threads")
    forced = [*overrides, *([] if threads is None else [f"threads={threads}"]), "tracker.init=groundtruth"]
    base = load_config(config, forced)
    jobs = []
    for tracker in resolve_trackers(list(trackers)):
        tracker_config = base if tracker.config_path is None else load_config(tracker.config_path, forced)
        for folder in clip_folders:
            folder = Path(folder)
            jobs.append(
                Job(
                    tracker=tracker.name,
                    clip=folder.name,
                    clip_path=str(folder),
                    result=str(Path(out) / tracker.name / folder.name),
                    config=tracker_config,
                    factory=tracker.factory,
                    max_frames=max_frames,
                    threads=threads,
                )
            )
    return jobs


# -- running one job ----------------------------------------------------------------------------------------


@dataclass
class Row:
    """The scores of one job. ``auc``, ``precision_20``, ``center_error`` (px, original frames) and ``fps`` are
    None where no score is possible; ``status`` is ``scored``, ``unscored`` (no ground truth), ``skipped`` (not
    run) or ``failed``, explained by ``note``; ``success`` ``(21,)`` and ``precision`` ``(51,)`` are the clip's
    curves; ``ran`` says whether this call tracked it (False: read back from a finished result); ``threads``
    the torch and OpenCV threads it was tracked at (None: not tracked, or a result written before the count was
    recorded)."""

    tracker: str
    clip: str
    auc: float | None = None
    precision_20: float | None = None
    center_error: float | None = None
    fps: float | None = None
    status: str = SCORED
    note: str = ""
    success: torch.Tensor | None = field(default=None, repr=False)
    precision: torch.Tensor | None = field(default=None, repr=False)
    ran: bool = False
    threads: int | None = None

    @property
    def scored(self) -> bool:
        return self.status == SCORED

    @property
    def failed(self) -> bool:
        return self.status == FAILED


def open_job_clip(job: Job) -> Clip:
    """The job's clip at the config's working size, cut to ``max_frames``."""
    clip = open_clip(job.clip_path, max_side=job.config.data.max_side)
    if job.max_frames is not None and job.max_frames < len(clip):
        clip = clip.slice(0, job.max_frames)
    return clip


def start_box(clip: Clip) -> torch.Tensor | None:
    """Frame 1's ground-truth box ``(4,)`` in working pixels, None when the clip has none there."""
    if clip.groundtruth is None or torch.isnan(clip.groundtruth[0]).any():
        return None
    return clip.groundtruth[0]


class BoxTooSmall(SaltorchError):
    """The start box is smaller than the tracker's ``min_box_side``: the job is skipped (see
    :mod:`saltorch.baselines`)."""


def track(job: Job, clip: Clip) -> tuple[torch.Tensor, list[float], str]:
    """Track ``clip`` with a fresh tracker of the job: boxes ``(T, 4)`` in its working pixels, seconds per
    frame, and what the track started from (``groundtruth``, or ``saliency`` on a clip without a first box:
    the tracker's own detection).

    Raises:
        StartBoxRequired: the clip has no first box and the tracker cannot find the object itself.
        BadStartBox: the first ground-truth box is one no tracker can start from (zero area, outside the frame,
            1 px a side: :func:`saltorch.protocol.check_start_box`), naming its file and line.
        BoxTooSmall: the start box's shorter side (working pixels) is under the tracker's ``min_box_side``.
    """
    box = start_box(clip)
    if box is not None:
        check_clip_start_box(clip)  # as read from the file, before a tracker is built
    config = job.config if box is not None else _with_init(job.config, "saliency")
    tracker = build_tracker(job.factory, config)
    minimum = getattr(tracker, "min_box_side", None)
    if box is not None and minimum is not None and float(box[2:].min()) < minimum:
        raise BoxTooSmall(
            f"start box {float(box[2]):.1f}x{float(box[3]):.1f} px at the working size (data.max_side="
            f"{job.config.data.max_side}) is under {job.tracker}'s minimum of {minimum:g} px a side: not run")
    result = run_tracker(tracker, clip, box)
    return result.boxes, result.seconds, "groundtruth" if box is not None else "saliency"


def _read_record(job: Job) -> dict | None:
    try:
        record = json.loads(job.record_path.read_text())
    except (OSError, ValueError):
        return None
    return record if isinstance(record, dict) else None


def is_finished(job: Job) -> bool:
    """Whether the job's boxes and record are on disk, whole, and made by this job's tracker and config."""
    record = _read_record(job)
    return (
        record is not None
        and record.get("fingerprint") == job.fingerprint
        and isinstance(record.get("seconds"), list)
        and job.boxes_path.is_file()
    )


def score_job(job: Job, clip: Clip | None = None, ran: bool = False) -> Row:
    """Score a finished job from what it wrote (so a fresh and a resumed run give the same numbers)."""
    clip = open_job_clip(job) if clip is None else clip
    record = _read_record(job) or {}
    seconds = [float(s) for s in record.get("seconds", [])]
    boxes = torch.from_numpy(read_groundtruth(job.boxes_path))
    if len(boxes) != len(clip) or len(seconds) != len(clip):
        raise SaltorchError(
            f"{job.boxes_path}: {len(boxes)} boxes and {len(seconds)} times for the {len(clip)} frames of {job.clip}"
        )
    total = sum(seconds)
    fps = len(seconds) / total if total > 0 else None
    threads = record.get("threads") if isinstance(record.get("threads"), int) else None
    if clip.groundtruth is None:
        return Row(job.tracker, job.clip, fps=fps, status=UNSCORED, ran=ran, threads=threads,
                   note=f"{job.clip} has no ground truth: tracked from saltorch's own detection, no score possible")
    # the file's float64 boxes, not the working-size float32 ones scaled back: a round trip can move an IoU
    # across a threshold
    truth = clip.native_groundtruth
    scores = evaluate(boxes, truth, seconds)
    note = "started from its own detection (no ground-truth box on frame 1)" if record.get("start") == "saliency" else ""
    return Row(
        job.tracker,
        job.clip,
        auc=scores["auc"],
        precision_20=scores["precision_20"],
        center_error=scores["center_error"],
        fps=fps,
        note=note,
        success=success_curve(boxes, truth),
        precision=precision_curve(boxes, truth),
        ran=ran,
        threads=threads,
    )


def run_job(job: Job) -> Row:
    """Track, write and score one job at its :attr:`Job.thread_count` (torch and OpenCV, process-wide); an
    exception becomes a ``failed`` row (the traceback goes to ``<result>.error.txt``). KeyboardInterrupt is let
    through: the job leaves nothing that looks finished."""
    threads = job.thread_count
    set_threads(threads)  # a saltorch tracker sets torch's count again from its config: the same number
    try:
        clip = open_job_clip(job)
        try:
            boxes, seconds, start = track(job, clip)
        except StartBoxRequired:
            return Row(job.tracker, job.clip, status=SKIPPED,
                       note=f"{job.tracker} cannot start on {job.clip}: no ground-truth box on frame 1, no score possible")
        except (BoxTooSmall, BadStartBox) as error:
            return Row(job.tracker, job.clip, status=SKIPPED, note=str(error), ran=True)
        job.boxes_path.parent.mkdir(parents=True, exist_ok=True)
        job.record_path.unlink(missing_ok=True)  # an old record must not vouch for the new boxes
        write_groundtruth(job.boxes_path, clip.to_native(boxes))
        record = {"tracker": job.tracker, "clip": job.clip, "frames": len(seconds), "start": start,
                  "fingerprint": job.fingerprint, "threads": threads, "seconds": [float(s) for s in seconds]}
        write_text(job.record_path, json.dumps(record) + "\n")
        job.error_path.unlink(missing_ok=True)
        return score_job(job, clip, ran=True)
    except Exception as error:
        message = f"{type(error).__name__}: {error}".splitlines()[0]
        try:
            job.error_path.parent.mkdir(parents=True, exist_ok=True)
            write_text(job.error_path, traceback.format_exc())
        except OSError:
            pass
        return Row(job.tracker, job.clip, status=FAILED, note=message, ran=True)


def _finished_row(job: Job) -> Row | None:
    """The row of a finished job, None when its result no longer fits the clip (then it is run again)."""
    try:
        return score_job(job)
    except Exception:
        return None


# -- running many -------------------------------------------------------------------------------------------


def _run_local(pending, jobs, workers, record) -> None:
    if workers == 1:
        for index in pending:
            record(index, run_job(jobs[index]))
        return
    executor = ProcessPoolExecutor(workers, mp_context=multiprocessing.get_context("spawn"))
    try:
        futures = {executor.submit(run_job, jobs[index]): index for index in pending}
        for future in as_completed(futures):
            index = futures[future]
            try:
                row = future.result()
            except Exception as error:  # the worker died (e.g. out of memory): this job failed, go on
                job = jobs[index]
                row = Row(job.tracker, job.clip, status=FAILED, note=f"{type(error).__name__}: {error}", ran=True)
            record(index, row)
    except BaseException:
        # Ctrl-C reached the workers too, but they would go on with the jobs already queued to them: stop them
        # (what they were writing is atomic, so nothing half-written is ever taken as finished)
        processes = list((getattr(executor, "_processes", None) or {}).values())
        for process in processes:
            process.terminate()
        _wait_for(processes)
        executor.shutdown(wait=False, cancel_futures=True)
        raise
    executor.shutdown(wait=True)


def _wait_for(processes, seconds: float = 10.0) -> None:
    """Join terminated processes; kill those still alive after ``seconds``, so none outlives the run."""
    deadline = time.monotonic() + seconds
    for process in processes:
        process.join(max(0.0, deadline - time.monotonic()))
    for process in processes:
        if process.is_alive():
            process.kill()
            process.join(5)


def _isolated_job(job: Job, sender) -> None:
    """The body of a job's own process (``--job-timeout``): run it, send its row back."""
    # plain pickle bytes: torch's reducers would pass the curves' storage through shared memory, gone with
    # this process when it ends
    sender.send_bytes(pickle.dumps(run_job(job)))
    sender.close()


def _timed_out(job: Job, timeout: float) -> Row:
    note = f"timed out after {timeout:g} s (--job-timeout): stopped"
    try:
        job.error_path.parent.mkdir(parents=True, exist_ok=True)
        write_text(job.error_path, note + "\n")
    except OSError:
        pass
    return Row(job.tracker, job.clip, status=FAILED, note=note, ran=True)


def _receive(receiver) -> Row | None:
    try:
        return pickle.loads(receiver.recv_bytes()) if receiver.poll() else None
    except (EOFError, OSError):
        return None


def _run_isolated(pending, jobs, workers, timeout, record) -> None:
    """Each job in a process of its own (``spawn``), at most ``workers`` at once; a job still running after
    ``timeout`` seconds is killed (a tracker stuck inside a C++ call included) and recorded as failed."""
    context = multiprocessing.get_context("spawn")
    queue = list(pending)
    running: dict[int, tuple] = {}
    try:
        while queue or running:
            while queue and len(running) < workers:
                index = queue.pop(0)
                receiver, sender = context.Pipe(duplex=False)
                process = context.Process(target=_isolated_job, args=(jobs[index], sender), daemon=True)
                process.start()
                sender.close()
                running[index] = (process, receiver, time.monotonic())
            multiprocessing.connection.wait([r for _, r, _ in running.values()] + [p.sentinel for p, _, _ in
                                                                                  running.values()], timeout=0.2)
            for index, (process, receiver, started) in list(running.items()):
                job = jobs[index]
                alive = process.is_alive()  # before the poll: a process that sent its row and ended is read
                row = _receive(receiver)
                if row is None and not alive:
                    row = Row(job.tracker, job.clip, status=FAILED, ran=True,
                              note=f"the job's process died (exit code {process.exitcode})")
                elif row is None and time.monotonic() - started > timeout:
                    process.kill()
                    process.join(5)
                    _remove_partials([job])
                    row = _timed_out(job, timeout)
                if row is not None:
                    process.join(5)
                    receiver.close()
                    del running[index]
                    record(index, row)
    except BaseException:
        processes = [process for process, _, _ in running.values()]
        for process in processes:
            process.terminate()
        _wait_for(processes)
        raise


def _remove_partials(jobs: Sequence[Job]) -> None:
    """Remove the hidden ``.<name>.partial`` files an interrupted write of these jobs may have left."""
    for job in jobs:
        for path in (job.boxes_path, job.record_path, job.error_path):
            path.with_name(f".{path.name}.partial").unlink(missing_ok=True)


def _import_ray():
    try:
        import ray
    except ImportError:
        raise SaltorchError(
            "--backend ray: ray is not installed; pip install 'saltorch[ray]' (or 'ray>=2.40')"
        ) from None
    return ray


def _run_ray(pending, jobs, address, record) -> None:
    ray = _import_ray()
    started_here = not ray.is_initialized()
    if started_here:
        try:
            ray.init(address=address, include_dashboard=False, log_to_driver=False)
        except Exception as error:
            raise SaltorchError(f"--ray-address {address or '(local)'}: cannot start or reach Ray ({error})") from None
    refs: dict = {}
    try:
        remote = ray.remote(num_cpus=1)(run_job)
        refs = {remote.remote(jobs[index]): index for index in pending}
        waiting = list(refs)
        while waiting:
            ready, waiting = ray.wait(waiting, num_returns=1)
            index = refs[ready[0]]
            try:
                row = ray.get(ready[0])
            except Exception as error:  # the task's worker died
                job = jobs[index]
                note = f"{type(error).__name__}: {error}".splitlines()[0]
                row = Row(job.tracker, job.clip, status=FAILED, note=note, ran=True)
            record(index, row)
    except BaseException:
        for ref in refs:
            ray.cancel(ref, force=True)
        raise
    finally:
        if started_here:
            ray.shutdown()


def run_jobs(
    jobs: Sequence[Job],
    workers: int = 1,
    backend: str = "local",
    ray_address: str | None = None,
    progress: bool = True,
    job_timeout: float | None = None,
) -> list[Row]:
    """Run the jobs not finished yet and score every job; rows in the order of ``jobs``.

    Args:
        workers: 1 runs the jobs in this process; more, in that many ``spawn`` worker processes
            (``backend="local"``). A job of a tracker built without the config and without ``threads`` of its
            own (no ``--threads``) gets :func:`~saltorch.experiment.threads_per_worker` (``max(1, cores //
            workers)``; 1 on Ray, whose tasks take one CPU each); a saltorch config's job runs at its
            ``threads`` whatever the workers, so that its boxes stay the same, with a warning on stderr when
            the workers' threads together exceed the cores (:func:`oversubscription`).
        backend: ``local`` or ``ray`` (Ray tasks of one CPU each; ``ray_address`` None starts a local Ray, and
            Ray's cluster sets the parallelism, not ``workers``).
        progress: a tqdm bar over the jobs.
        job_timeout: seconds a job may run (None: no limit); with a limit every job runs in a process of its
            own (the start of a process per job: a few seconds each), one still running then is killed and
            recorded as failed, and the run goes on (local backend only).

    An interruption (Ctrl-C, SIGTERM through :func:`saltorch.experiment.run_command`) ends every worker
    process before it is let through, keeps the finished jobs and removes the half-written files.
    """
    if job_timeout is not None and not (isinstance(job_timeout, (int, float)) and not isinstance(job_timeout, bool)
                                        and math.isfinite(job_timeout) and job_timeout > 0):
        raise SaltorchError(f"--job-timeout: got {job_timeout!r}, allowed: a number of seconds > 0")
    if job_timeout is not None and backend != "local":
        raise SaltorchError("--job-timeout: applies to --backend local only")
    if backend not in BACKENDS:
        raise SaltorchError(f"--backend: got {backend!r}, allowed: {', '.join(BACKENDS)}")
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise SaltorchError(f"--workers: got {workers!r}, allowed: an integer >= 1")
    if backend == "ray":
        _import_ray()  # fail before anything runs
    jobs = with_threads(jobs, workers, backend)
    rows: dict[int, Row] = {}
    pending = []
    for index, job in enumerate(jobs):
        row = _finished_row(job) if is_finished(job) else None
        if row is None:
            pending.append(index)
        else:
            rows[index] = row
    warning = None if backend == "ray" else oversubscription([jobs[index] for index in pending], workers)
    if warning:
        print(f"saltorch: warning: {warning}", file=sys.stderr)
    with tqdm(total=len(jobs), initial=len(jobs) - len(pending), desc="jobs", unit="job", disable=not progress) as bar:

        def record(index: int, row: Row) -> None:
            rows[index] = row
            bar.set_postfix_str(f"{row.tracker}/{row.clip}" + (" failed" if row.status == FAILED else ""), refresh=False)
            bar.update()

        try:
            if backend == "ray":
                _run_ray(pending, list(jobs), ray_address, record)
            elif job_timeout is not None:
                _run_isolated(pending, list(jobs), workers, float(job_timeout), record)
            else:
                _run_local(pending, list(jobs), workers, record)
        except BaseException:
            _remove_partials([jobs[index] for index in pending])
            raise
    return [rows[index] for index in range(len(jobs))]


def with_threads(jobs: Sequence[Job], workers: int, backend: str = "local") -> list[Job]:
    """``jobs`` with the default thread count filled in where a job has none (no ``--threads``):
    :func:`~saltorch.experiment.threads_per_worker` of ``workers`` on the local backend, 1 on Ray (a task takes
    one CPU). It counts for the trackers built without the config only (:attr:`Job.thread_count`)."""
    spare = 1 if backend == "ray" else threads_per_worker(workers)
    return [job if job.threads is not None else dataclasses.replace(job, threads=spare) for job in jobs]


def oversubscription(jobs: Sequence[Job], workers: int, cores: int | None = None) -> str | None:
    """The warning when ``workers`` parallel jobs of these would run more threads than ``cores`` (default
    :func:`~saltorch.experiment.available_cores`), naming who and what fits; None when they fit. Too many
    threads only slow the jobs (each waits for the others' cores): no box changes."""
    cores = available_cores() if cores is None else cores
    parallel = min(workers, len(jobs))
    if not jobs or parallel < 1:
        return None
    busiest = max(jobs, key=lambda job: job.thread_count)
    threads = busiest.thread_count
    if parallel * threads <= cores:
        return None
    whose = (f"{busiest.tracker}'s config says threads={threads}" if takes_config(tracker_factory(busiest.factory))
             else f"{busiest.tracker} runs at --threads {threads}")
    return (f"{parallel} workers x {threads} threads ({whose}) = {parallel * threads} threads on {cores} cores: the "
            f"jobs will slow each other down (the boxes do not change); --workers {max(1, cores // threads)} fits "
            f"the cores, or --threads {threads_per_worker(parallel, cores)} (for a saltorch config that is "
            "the override threads=N, a config of its own whose boxes differ)")


def run_job_groups(
    groups: dict[Hashable, Sequence[Job]],
    workers: int = 1,
    backend: str = "local",
    ray_address: str | None = None,
    progress: bool = True,
    interleave: bool = False,
    summaries: dict[Hashable, Path] | None = None,
    plots: bool = True,
) -> dict[Hashable, list[Row]]:
    """Run several groups of jobs (a sweep's points, an experiment's variants) in one pool; the rows per group.

    Args:
        groups: group name -> its jobs (from :func:`plan_jobs`).
        interleave: run the groups' jobs round-robin (the first job of every group, then the second, ...):
            a stretch of load from elsewhere on the machine then slows every group a little, not one a lot.
        summaries: group name -> a folder to :func:`summarise` that group's rows into (with ``plots``).
    """
    names = list(groups)
    if interleave:
        longest = max((len(groups[name]) for name in names), default=0)
        order = [(name, i) for i in range(longest) for name in names if i < len(groups[name])]
    else:
        order = [(name, i) for name in names for i in range(len(groups[name]))]
    rows = run_jobs([groups[name][i] for name, i in order], workers, backend, ray_address, progress)
    by_group: dict[Hashable, list[Row | None]] = {name: [None] * len(groups[name]) for name in names}
    for (name, i), row in zip(order, rows):
        by_group[name][i] = row
    for name, folder in (summaries or {}).items():
        if by_group[name]:
            summarise(by_group[name], folder, plots=plots)
    return by_group


LOCK_NAME = ".saltorch.lock"
SUMMARY_FILES = ("summary.csv", "summary.md", "errors.csv", "success.png", "precision.png", "attributes.csv",
                 "attributes.md", "attributes.png")


@contextlib.contextmanager
def output_lock(out: str | Path, option: str = "--out"):
    """Hold ``<out>/.saltorch.lock`` (an exclusive ``flock``, released when the process ends however it ends)
    while the block runs, so two live runs never write into one folder; ``out`` is made first. Taking the lock
    writes this process's id into it, so a location that cannot be written (read-only, full, not a folder)
    stops here, before any job.

    Raises:
        SaltorchError: ``<option> <out>: ...`` naming what is wrong, or the process that holds the lock.
    """
    out = Path(out)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as error:
        raise SaltorchError(f"{option} {out}: cannot create it ({error.strerror})") from None
    with contextlib.ExitStack() as stack:
        try:
            stack.enter_context(file_lock(out / LOCK_NAME))
        except FolderBusy as busy:
            raise SaltorchError(f"{option} {out}: another run (pid {busy.holder}) is writing into it; wait for it "
                                f"to end or give another {option}") from None
        except OSError as error:
            raise SaltorchError(f"{option} {out}: cannot write there ({error.strerror})") from None
        yield out


def check_output(out: str | Path, jobs: Sequence[Job], overwrite: bool = False) -> None:
    """Before the first job: every file and folder the run writes under ``out`` can be written, and no
    tracker's folder holds results of another config of it (see the module docstring).

    With ``overwrite``, those results of another config are removed instead.

    Raises:
        SaltorchError: ``--out <out>: ...``, one line naming the path and the reason.
    """
    out = Path(out)
    for name in SUMMARY_FILES:
        if (out / name).exists() and not (out / name).is_file():
            raise SaltorchError(f"--out {out}: {name} is there and is not a file: cannot write the summary")
    by_folder: dict[Path, list[Job]] = {}
    for job in jobs:
        by_folder.setdefault(job.boxes_path.parent, []).append(job)
    for folder, mine in by_folder.items():
        probe = folder / ".saltorch-probe"
        try:
            folder.mkdir(parents=True, exist_ok=True)
            write_text(probe, "probe\n")
            probe.unlink()
        except OSError as error:
            raise SaltorchError(f"--out {out}: cannot write into {folder} ({error.strerror})") from None
        fingerprints = {job.fingerprint for job in mine}
        others = []
        for record_path in sorted(folder.glob("*.json")):
            try:
                record = json.loads(record_path.read_text())
            except (OSError, ValueError):
                continue
            if isinstance(record, dict) and "fingerprint" in record and record["fingerprint"] not in fingerprints:
                others.append(record_path)
        if not others:
            continue
        if not overwrite:
            raise SaltorchError(
                f"--out {out}: {folder.name}/ holds results of another config or --max-frames of "
                f"{mine[0].tracker} ({len(others)} clips, e.g. {others[0].stem}); name this config apart (a config "
                "YAML in --trackers is named by its stem), give another --out, or --overwrite to replace them")
        for record_path in others:
            for suffix in (".json", ".txt", ".error.txt"):
                record_path.with_name(record_path.stem + suffix).unlink(missing_ok=True)


def evaluate_trackers(
    clips_dir: str | Path | Sequence[str | Path] | None,
    trackers: str | Sequence[str | TrackerSpec],
    out: str | Path,
    config: str | Path | None = None,
    overrides: Sequence[str] = (),
    max_frames: int | None = None,
    workers: int = 1,
    backend: str = "local",
    ray_address: str | None = None,
    progress: bool = True,
    plots: bool = True,
    clip_list: str | Path | None = None,
    overwrite: bool = False,
    job_timeout: float | None = None,
    results: Sequence[str] = (),
    threads: int | None = None,
) -> list[Row]:
    """Every tracker on every clip of ``clips_dir`` or ``clip_list`` (see :func:`find_clips` and the module
    docstring), then :func:`summarise`.

    Args:
        overwrite: replace results of another config of a tracker in its folder (else the run stops).
        job_timeout: seconds a job may run (see :func:`run_jobs`).
        results: ``NAME=DIR`` saved result folders of other trackers, scored beside (see :func:`load_results`).
        threads: ``--threads``, every job's torch and OpenCV threads (see :func:`plan_jobs` and :func:`run_jobs`
            for the default).

    Returns:
        One :class:`Row` per tracker and clip, tracker-major, clips in the given order; then the rows of
        ``results``.

    Raises:
        SaltorchError: bad input (folder, tracker, config, backend, an output location that cannot be written,
            another live run on ``out``), before anything runs. A job that raises does not raise here: its row
            says ``failed``.
    """
    folders = find_clips(clips_dir, clip_list)
    specs = resolve_trackers(trackers)
    saved = parse_results(results, [spec.name for spec in specs])
    jobs = plan_jobs(folders, specs, out, config, overrides, max_frames, threads)
    if job_timeout is not None:
        run_jobs([], job_timeout=job_timeout, backend=backend)  # check the value before anything is written
    with output_lock(out) as out:
        check_output(out, jobs, overwrite)
        loaded = [row for name, directory in saved for row in load_results(name, directory, jobs[:len(folders)])]
        rows = run_jobs(jobs, workers, backend, ray_address, progress, job_timeout=job_timeout) + loaded
        summarise(rows, out, plots=plots, attributes=clip_attributes(folders))
    return rows


def parse_results(items: Sequence[str], taken: Sequence[str] = ()) -> list[tuple[str, Path]]:
    """``--results NAME=DIR`` items as ``(name, folder)``; names unique and apart from the trackers' (``taken``).

    >>> parse_results(["old=."])
    [('old', PosixPath('.'))]
    """
    parsed: list[tuple[str, Path]] = []
    for item in items:
        name, equals, directory = str(item).partition("=")
        name = name.strip()
        if not equals or not name or not directory or "/" in name:
            raise SaltorchError(f"--results: got {item!r}, allowed: NAME=DIR (a name for the tables, the folder of "
                                "its <clip>.txt result files)")
        if name in taken or name in [n for n, _ in parsed]:
            raise SaltorchError(f"--results: {name!r} names another tracker or result folder already")
        folder = Path(directory).expanduser()
        if not folder.is_dir():
            raise SaltorchError(f"--results {item}: {folder} is not a folder")
        parsed.append((name, folder))
    return parsed


def load_results(name: str, directory: str | Path, jobs: Sequence[Job]) -> list[Row]:
    """Score another tracker's saved results, ``<directory>/<clip>.txt`` for each job's clip (OTB text, one
    ``x,y,w,h`` line per frame, 1-based pixels of the original frames: the layout :mod:`saltorch.evaluate`
    writes per tracker, and pytracking's), against the clip's ground truth, at the jobs' ``--max-frames``
    (a longer file is cut to the clip's frames). Rows of tracker ``name``: ``skipped`` where the file is
    missing, ``failed`` where it does not read or is shorter than the clip; no fps (not timed here)."""
    rows = []
    for job in jobs:
        path = Path(directory) / f"{job.clip}.txt"
        if not path.is_file():
            rows.append(Row(name, job.clip, status=SKIPPED, note=f"no result file {path}"))
            continue
        try:
            clip = open_job_clip(job)
            boxes = torch.from_numpy(read_groundtruth(path))
            if len(boxes) < len(clip):
                raise SaltorchError(f"{path}: {len(boxes)} boxes for the {len(clip)} frames of {job.clip}")
            boxes = boxes[: len(clip)]
            truth = clip.native_groundtruth
            if truth is None:
                rows.append(Row(name, job.clip, status=UNSCORED, note=f"{job.clip} has no ground truth"))
                continue
            scores = evaluate(boxes, truth)
        except Exception as error:
            rows.append(Row(name, job.clip, status=FAILED, note=f"{type(error).__name__}: {error}".splitlines()[0]))
            continue
        rows.append(Row(name, job.clip, auc=scores["auc"], precision_20=scores["precision_20"],
                        center_error=scores["center_error"], note=f"loaded from {path}",
                        success=success_curve(boxes, truth), precision=precision_curve(boxes, truth)))
    return rows


def clip_attributes(folders: Sequence[str | Path]) -> dict[str, list[str]]:
    """Clip name -> its OTB attributes (``IV``, ``SV``, ...) from the ``attributes`` list of its ``meta.json``
    (none: no file, or no such list)."""
    attributes = {}
    for folder in folders:
        folder = Path(folder)
        try:
            meta = json.loads((folder / "meta.json").read_text())
        except (OSError, ValueError):
            meta = {}
        values = meta.get("attributes") if isinstance(meta, dict) else None
        attributes[folder.name] = [str(v) for v in values] if isinstance(values, list) else []
    return attributes


# -- tables and plots -------------------------------------------------------------------------------------


def _cell(value: float | None, digits: int) -> str:
    if value is None:
        return ""
    return "inf" if math.isinf(value) else f"{value:.{digits}f}"


def _clips(count: int) -> str:
    return f"{count} clip" if count == 1 else f"{count} clips"


def _mean(values) -> float | None:
    values = [v for v in values if v is not None and math.isfinite(v)]
    return sum(values) / len(values) if values else None


def summary_csv(rows: Sequence[Row]) -> str:
    """``tracker,clip,auc,precision_20,center_error,fps``, one line per row, empty cells for no score."""
    stream = io.StringIO()
    writer = csv.writer(stream, lineterminator="\n")
    writer.writerow(SUMMARY_COLUMNS)
    for row in rows:
        writer.writerow([row.tracker, row.clip, _cell(row.auc, 6), _cell(row.precision_20, 6),
                         _cell(row.center_error, 3), _cell(row.fps, 3)])
    return stream.getvalue()


def common_clips(rows: Sequence[Row]) -> list[str]:
    """The clips every tracker scored, in first-seen order: the clips the means are over, so that every
    tracker's mean is over the same clips. A tracker that scored no clip at all (every job failed or was not
    run) does not narrow them; it has no mean.

    >>> rows = [Row("a", "c0"), Row("a", "c1"), Row("b", "c0"), Row("b", "c1", status=SKIPPED), Row("c", "c0", status=FAILED)]
    >>> common_clips(rows)
    ['c0']
    """
    trackers = [name for name in dict.fromkeys(row.tracker for row in rows)
                if any(row.tracker == name and row.scored for row in rows)]
    scored = {(row.tracker, row.clip) for row in rows if row.scored}
    return [clip for clip in dict.fromkeys(row.clip for row in rows)
            if trackers and all((name, clip) in scored for name in trackers)]


def tracker_means(rows: Sequence[Row], clips: Sequence[str] | None = None) -> dict[str, dict]:
    """Per tracker (in first-seen order): ``clips`` (its rows), ``scored`` (the clips it scored), ``common``
    (the clips the means are over: ``clips``, default :func:`common_clips`) and the mean of each score over
    those, with the mean success and precision curves (``None`` when there are none), and ``threads``, the
    thread counts those rows were tracked at (sorted; a resumed run may hold several)."""
    common = set(common_clips(rows) if clips is None else clips)
    means = {}
    for name in dict.fromkeys(row.tracker for row in rows):
        mine = [row for row in rows if row.tracker == name]
        scored = [row for row in mine if row.status == SCORED]
        over = [row for row in scored if row.clip in common]
        means[name] = {
            "clips": len(mine),
            "scored": len(scored),
            "common": len(over),
            "auc": _mean(r.auc for r in over),
            "precision_20": _mean(r.precision_20 for r in over),
            "center_error": _mean(r.center_error for r in over),
            "fps": _mean(r.fps for r in over),
            "threads": sorted({r.threads for r in over if r.threads is not None}),
            "success": torch.stack([r.success for r in over]).mean(0) if over else None,
            "precision": torch.stack([r.precision for r in over]).mean(0) if over else None,
        }
    return means


def left_out_of_means(rows: Sequence[Row]) -> dict[str, str]:
    """Clip -> why it is not in the means (which tracker did not score it, and how), for the clips outside
    :func:`common_clips`."""
    common = set(common_clips(rows))
    why: dict[str, list[str]] = {}
    for row in rows:
        if row.clip not in common:
            why.setdefault(row.clip, [])
            if not row.scored:
                why[row.clip].append(f"{row.tracker}: {row.status}")
    return {clip: ", ".join(reasons) or "scored by some trackers only" for clip, reasons in why.items()}


def summary_markdown(rows: Sequence[Row]) -> str:
    """Means per tracker, the per-clip table (success AUC and precision at 20 px) and a note per row that has
    one (no score possible, failed)."""
    means = tracker_means(rows)
    clips = list(dict.fromkeys(row.clip for row in rows))
    common = common_clips(rows)
    left_out = left_out_of_means(rows)
    lines = [
        f"Means over the {_clips(len(common))} every tracker scored"
        + (f" ({len(left_out)} of {len(clips)} clips left out: {'; '.join(f'{c} ({w})' for c, w in left_out.items())})"
           if left_out else "") + ":",
        "",
        f"| tracker | clips scored | mean AUC ({_clips(len(common))}) | mean precision@20 | mean centre error (px) "
        "| mean fps | threads |",
        "|---|---|---|---|---|---|---|",
    ]
    for name, m in means.items():
        lines.append(f"| {name} | {m['scored']} of {m['clips']} | {_cell(m['auc'], 3)} | {_cell(m['precision_20'], 3)} "
                     f"| {_cell(m['center_error'], 1)} | {_cell(m['fps'], 1)} | {', '.join(map(str, m['threads']))} |")
    lines += ["", "Per clip, success AUC (precision at 20 px):", "",
              "| clip | " + " | ".join(means) + " |", "|---|" + "---|" * len(means)]
    by_key = {(row.tracker, row.clip): row for row in rows}
    for clip in clips:
        cells = []
        for name in means:
            row = by_key.get((name, clip))
            if row is None:
                cells.append("")
            elif row.status == SCORED:
                cells.append(f"{row.auc:.3f} ({row.precision_20:.2f})")
            else:
                cells.append({UNSCORED: "no score", SKIPPED: "not run", FAILED: "failed"}[row.status])
        lines.append(f"| {clip}{'' if clip in common else ' (not in the means)'} | " + " | ".join(cells) + " |")
    notes = [row for row in rows if row.note]
    if notes:
        lines += ["", "Notes:", ""] + [f"- {row.tracker} / {row.clip}: {row.note}" for row in notes]
    return "\n".join(lines) + "\n"


def errors_csv(rows: Sequence[Row]) -> str:
    stream = io.StringIO()
    writer = csv.writer(stream, lineterminator="\n")
    writer.writerow(("tracker", "clip", "error"))
    for row in rows:
        if row.status == FAILED:
            writer.writerow((row.tracker, row.clip, row.note))
    return stream.getvalue()


def attribute_table(rows: Sequence[Row], attributes: dict[str, Sequence[str]]) -> list[dict]:
    """Per attribute (sorted), over the clips of :func:`common_clips` that have it: ``attribute``, ``clips``
    (their names) and ``means`` (:func:`tracker_means` over them). Attributes of no common clip are left out."""
    common = common_clips(rows)
    names = sorted({a for clip in common for a in attributes.get(clip, ())})
    table = []
    for name in names:
        clips = [clip for clip in common if name in attributes.get(clip, ())]
        table.append({"attribute": name, "clips": clips, "means": tracker_means(rows, clips)})
    return table


def attributes_csv(table: Sequence[dict]) -> str:
    """``attribute,clips,tracker,auc,precision_20``, one line per attribute and tracker."""
    stream = io.StringIO()
    writer = csv.writer(stream, lineterminator="\n")
    writer.writerow(("attribute", "clips", "tracker", "auc", "precision_20"))
    for entry in table:
        for tracker, m in entry["means"].items():
            writer.writerow((entry["attribute"], len(entry["clips"]), tracker, _cell(m["auc"], 6),
                             _cell(m["precision_20"], 6)))
    return stream.getvalue()


def attributes_markdown(table: Sequence[dict]) -> str:
    """Mean success AUC per attribute (a line each, with its clip count) and tracker (a column each)."""
    trackers = list(table[0]["means"]) if table else []
    lines = ["Mean success AUC per OTB attribute, over the clips every tracker scored that have it:", "",
             "| attribute | clips | " + " | ".join(trackers) + " |", "|---|---|" + "---|" * len(trackers)]
    for entry in table:
        cells = [_cell(entry["means"][t]["auc"], 3) for t in trackers]
        lines.append(f"| {entry['attribute']} | {len(entry['clips'])} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def summarise(rows: Sequence[Row], out: str | Path, plots: bool = True,
              attributes: dict[str, Sequence[str]] | None = None) -> None:
    """Write ``summary.csv``, ``summary.md``, ``errors.csv`` (header only when nothing failed) and, with
    ``plots``, ``success.png`` and ``precision.png`` (per tracker, the mean curve over :func:`common_clips`,
    their count in the title). With ``attributes`` (clip -> OTB attributes, see :func:`clip_attributes`) where
    a common clip has one: ``attributes.csv``, ``attributes.md`` and (``plots``) ``attributes.png``, the OTB
    per-attribute success plots."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    write_text(out / "summary.csv", summary_csv(rows))
    write_text(out / "summary.md", summary_markdown(rows))
    write_text(out / "errors.csv", errors_csv(rows))
    count = len(common_clips(rows))
    if plots:
        means = tracker_means(rows)
        plot_success_comparison(out / "success.png", {n: m["success"] for n, m in means.items() if m["common"]},
                                title=f"Success plots of OPE ({_clips(count)})")
        plot_precision_comparison(out / "precision.png", {n: m["precision"] for n, m in means.items() if m["common"]},
                                  title=f"Precision plots of OPE ({_clips(count)})")
    table = attribute_table(rows, attributes or {})
    if table:
        write_text(out / "attributes.csv", attributes_csv(table))
        write_text(out / "attributes.md", attributes_markdown(table))
        if plots:
            plot_attribute_success(out / "attributes.png", table)


def plot_attribute_success(path: str | Path, table: Sequence[dict]) -> None:
    """The OTB per-attribute success plots: a panel per attribute of :func:`attribute_table`, titled with it
    and its clip count, one mean success curve per tracker, the legend ranked by AUC."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from saltorch.metrics import SUCCESS_THRESHOLDS
    from saltorch.viz import save_figure

    columns = min(3, len(table))
    lines = math.ceil(len(table) / columns)
    figure, axes = plt.subplots(lines, columns, figsize=(4.2 * columns, 3.6 * lines), squeeze=False)
    trackers = list(table[0]["means"])
    for axis, entry in zip(axes.flat, table):
        curves = [(t, m["success"]) for t, m in entry["means"].items() if m["success"] is not None]
        for name, curve in sorted(curves, key=lambda item: -float(item[1].mean())):
            axis.plot(SUCCESS_THRESHOLDS.numpy(), curve.numpy(), lw=1.6, color=f"C{trackers.index(name) % 10}",
                      label=f"{name} [{float(curve.mean()):.3f}]")
        axis.set(title=f"{entry['attribute']} ({_clips(len(entry['clips']))})", xlabel="overlap threshold",
                 ylabel="success rate", xlim=(0, 1), ylim=(0, 1.02))
        axis.legend(fontsize=7, loc="lower left")
    for axis in list(axes.flat)[len(table):]:
        axis.axis("off")
    figure.tight_layout()
    save_figure(figure, Path(path), dpi=80)


# -- command line -----------------------------------------------------------------------------------------


def build_parser(prog: str = "python -m saltorch.evaluate", clips: Path | None = None, trackers: str | None = None):
    """The command line of :func:`main`; ``clips`` and ``trackers`` give defaults (else ``--trackers`` is
    required, and ``--clips`` or ``--clip-list``)."""
    parser = argparse.ArgumentParser(prog=prog, description=__doc__.splitlines()[0])
    add_arguments(parser, clips=clips, trackers=REQUIRED if trackers is None else trackers,
                  out=True, config="config YAML of the tracker 'saltorch' (default: defaults)", max_frames=None,
                  workers=1, threads=THREADS)
    parser.add_argument("--clip-list", type=Path, default=None,
                        help="text file of clip folders, one a line (relative to the file, or absolute); "
                             "instead of --clips")
    parser.add_argument("--backend", choices=BACKENDS, default="local")
    parser.add_argument("--ray-address", default=None, help="Ray cluster address (default: start a local Ray)")
    parser.add_argument("--job-timeout", type=float, default=None, metavar="SECONDS",
                        help="stop a job after this long, record it as failed and go on (each job then runs in a "
                             "process of its own)")
    parser.add_argument("--overwrite", action="store_true",
                        help="replace results of another config of a tracker in its folder (else the run stops)")
    parser.add_argument("--results", action="append", default=[], metavar="NAME=DIR",
                        help="another tracker's saved results, DIR/<clip>.txt (OTB text), scored beside; repeatable")
    parser.set_defaults(clips_default=clips)
    return add_arguments(parser, quiet="no progress bar", overrides="overrides of every saltorch config")


def evaluate_from_args(args: argparse.Namespace) -> list[Row]:
    """:func:`evaluate_trackers` on a parsed command line of :func:`build_parser`."""
    clips = args.clips
    if args.clip_list is not None and clips is not None and clips == getattr(args, "clips_default", None):
        clips = None  # a script's default --clips gives way to --clip-list
    return evaluate_trackers(
        clips, args.trackers, args.out, config=args.config, overrides=args.overrides,
        max_frames=args.max_frames, workers=args.workers, backend=args.backend,
        ray_address=args.ray_address, progress=not args.quiet, clip_list=args.clip_list,
        overwrite=args.overwrite, job_timeout=args.job_timeout, results=args.results, threads=args.threads,
    )



def skip_lines(rows: Sequence[Row]) -> list[str]:
    """A line per job this run decided not to track (``skipped`` after a look at the clip: a start box under a
    tracker's ``min_box_side``, or one no tracker can start from), ``skipped <tracker>/<clip>: <why>``; several
    trackers skipped on one clip for one reason (its start box) get one line, ``skipped <clip> (<trackers>):
    <why>``.

    >>> rows = [Row("kcf", "a", status=SKIPPED, note="gt.txt line 1: bad", ran=True),
    ...         Row("mil", "a", status=SKIPPED, note="gt.txt line 1: bad", ran=True),
    ...         Row("mil", "b", status=SKIPPED, note="too small", ran=True), Row("kcf", "b")]
    >>> skip_lines(rows)
    ['skipped a (kcf, mil): gt.txt line 1: bad', 'skipped mil/b: too small']
    """
    skipped = [row for row in rows if row.status == SKIPPED and row.ran]
    lines = []
    for clip in dict.fromkeys(row.clip for row in skipped):
        mine = [row for row in skipped if row.clip == clip]
        if len(mine) > 1 and len({row.note for row in mine}) == 1:
            lines.append(f"skipped {clip} ({', '.join(row.tracker for row in mine)}): {mine[0].note}")
        else:
            lines += [f"skipped {row.tracker}/{clip}: {row.note}" for row in mine]
    return lines


def report(rows: Sequence[Row], out: Path) -> int:
    """Print the per-tracker means and where the results are; the exit code: 1 (with one line naming them)
    when jobs failed, else 0."""
    print(summary_markdown(rows).split("\n\nPer clip")[0])
    for line in skip_lines(rows):
        print(line)
    print(f"-> {out}")
    return report_failures(rows)


@command(RESUMES)
def main(argv: list[str] | None = None) -> int:
    """Exit 0, 1 when a job failed, 2 for bad input (one line), 130 interrupted."""
    args = build_parser().parse_intermixed_args(argv)
    return report(evaluate_from_args(args), args.out)


if __name__ == "__main__":
    # run the module's own copy under its real name, so worker processes and Ray unpickle jobs and rows
    from saltorch.evaluate import main as _main

    sys.exit(_main())
