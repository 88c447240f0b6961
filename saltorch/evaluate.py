"""Several trackers on a folder of annotated clips, scored the OTB way.

    python -m saltorch.evaluate --clips DIR --trackers saltorch,camshift,kcf --out DIR [--config YAML]
                                [--max-frames N] [--workers W] [--backend local|ray] [--ray-address ADDR]
                                [key.sub=value ...]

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
recorded and the others go on; the run then exits 1 naming the failed jobs.
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import hashlib
import io
import json
import math
import multiprocessing
import sys
import traceback
from collections.abc import Hashable, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass, field
from pathlib import Path

import torch
from tqdm import tqdm

from saltorch.config import Config, dump_config, load_config
from saltorch.data import Clip, open_clip, read_groundtruth, write_groundtruth
from saltorch.data.clips import IMAGE_EXTENSIONS, natural_sort_key
from saltorch.errors import SaltorchError
from saltorch.experiment import REQUIRED, RESUMES, add_arguments, command, report_failures
from saltorch.metrics import evaluate, precision_curve, success_curve
from saltorch.outputs import write_text
from saltorch.protocol import StartBoxRequired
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
    "plan_jobs",
    "report",
    "resolve_tracker",
    "resolve_trackers",
    "run_job",
    "run_job_groups",
    "run_jobs",
    "score_job",
    "start_box",
    "summarise",
    "summary_csv",
    "summary_markdown",
    "track",
    "tracker_means",
]

BACKENDS = ("local", "ray")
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


def _has_images(folder: Path) -> bool:
    images = folder / "img" if (folder / "img").is_dir() else folder
    return any(p.suffix.lower() in IMAGE_EXTENSIONS and not p.name.startswith(".") for p in images.iterdir())


def find_clips(clips_dir: str | Path) -> list[Path]:
    """The OTB-style clip folders (images directly or in ``img/``) under ``clips_dir``, in natural name order;
    ``clips_dir`` itself when it is one. Hidden folders are left out.

    Raises:
        SaltorchError: ``clips_dir`` is missing, not a folder, or holds no clip folder.
    """
    root = Path(clips_dir)
    if not root.exists():
        raise SaltorchError(f"--clips {root}: does not exist")
    if not root.is_dir():
        raise SaltorchError(f"--clips {root}: not a folder")
    if _has_images(root):
        return [root]
    folders = sorted(
        (p for p in root.iterdir() if p.is_dir() and not p.name.startswith(".") and _has_images(p)),
        key=natural_sort_key,
    )
    if not folders:
        raise SaltorchError(f"--clips {root}: no clip folders (sub-folders with images, OTB layout)")
    return folders


@dataclass(frozen=True)
class Job:
    """One tracker on one clip; picklable, so it can go to a worker process or a Ray task.

    ``factory`` builds the tracker (see :func:`saltorch.trackers.build_tracker`) from ``config`` (``tracker.init``
    forced to ``groundtruth``); of a tracker built without the config only ``data.max_side`` counts. Results go
    to ``<result>.txt`` and ``<result>.json``.
    """

    tracker: str
    clip: str
    clip_path: str
    result: str
    config: Config
    factory: str = SALTORCH
    max_frames: int | None = None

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
) -> list[Job]:
    """Every (tracker, clip) job, tracker-major. Each saltorch config is loaded (and so checked) here.

    Args:
        clip_folders: the clips (see :func:`find_clips`).
        trackers: names or specs (see :func:`resolve_tracker`).
        out: results go to ``<out>/<tracker>/<clip>.*``.
        config: the config YAML of every tracker without one of its own (and the working size); None: defaults.
        overrides: ``key.sub=value`` applied to every saltorch config.
        max_frames: track only the first frames of each clip.

    Raises:
        ConfigError: a config that does not load, naming the file and the key.
    """
    if max_frames is not None and max_frames < 1:
        raise SaltorchError(f"--max-frames: got {max_frames}, allowed: an integer >= 1")
    forced = [*overrides, "tracker.init=groundtruth"]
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
                )
            )
    return jobs


# -- running one job ----------------------------------------------------------------------------------------


@dataclass
class Row:
    """The scores of one job. ``auc``, ``precision_20``, ``center_error`` (px, original frames) and ``fps`` are
    None where no score is possible; ``status`` is ``scored``, ``unscored`` (no ground truth), ``skipped`` (not
    run) or ``failed``, explained by ``note``; ``success`` ``(21,)`` and ``precision`` ``(51,)`` are the clip's
    curves; ``ran`` says whether this call tracked it (False: read back from a finished result)."""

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


def track(job: Job, clip: Clip) -> tuple[torch.Tensor, list[float], str]:
    """Track ``clip`` with a fresh tracker of the job: boxes ``(T, 4)`` in its working pixels, seconds per
    frame, and what the track started from (``groundtruth``, or ``saliency`` on a clip without a first box:
    the tracker's own detection).

    Raises:
        StartBoxRequired: the clip has no first box and the tracker cannot find the object itself.
    """
    box = start_box(clip)
    config = job.config if box is not None else _with_init(job.config, "saliency")
    result = run_tracker(build_tracker(job.factory, config), clip, box)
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
    if clip.groundtruth is None:
        return Row(job.tracker, job.clip, fps=fps, status=UNSCORED, ran=ran,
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
    )


def run_job(job: Job, single_thread: bool = False) -> Row:
    """Track, write and score one job; an exception becomes a ``failed`` row (the traceback goes to
    ``<result>.error.txt``). KeyboardInterrupt is let through: the job leaves nothing that looks finished."""
    if single_thread:  # worker processes share the machine: one thread each
        torch.set_num_threads(1)
    try:
        clip = open_job_clip(job)
        try:
            boxes, seconds, start = track(job, clip)
        except StartBoxRequired:
            return Row(job.tracker, job.clip, status=SKIPPED,
                       note=f"{job.tracker} cannot start on {job.clip}: no ground-truth box on frame 1, no score possible")
        job.boxes_path.parent.mkdir(parents=True, exist_ok=True)
        job.record_path.unlink(missing_ok=True)  # an old record must not vouch for the new boxes
        write_groundtruth(job.boxes_path, clip.to_native(boxes))
        record = {"tracker": job.tracker, "clip": job.clip, "frames": len(seconds), "start": start,
                  "fingerprint": job.fingerprint, "seconds": [float(s) for s in seconds]}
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


def _worker_init() -> None:
    torch.set_num_threads(1)


def _run_local(pending, jobs, workers, record) -> None:
    if workers == 1:
        for index in pending:
            record(index, run_job(jobs[index]))
        return
    executor = ProcessPoolExecutor(workers, mp_context=multiprocessing.get_context("spawn"), initializer=_worker_init)
    try:
        futures = {executor.submit(run_job, jobs[index], True): index for index in pending}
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
        for process in list((getattr(executor, "_processes", None) or {}).values()):
            process.terminate()
        executor.shutdown(wait=False, cancel_futures=True)
        raise
    executor.shutdown(wait=True)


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
        refs = {remote.remote(jobs[index], True): index for index in pending}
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
) -> list[Row]:
    """Run the jobs not finished yet and score every job; rows in the order of ``jobs``.

    Args:
        workers: 1 runs the jobs in this process; more, in that many ``spawn`` worker processes, one torch
            thread each (``backend="local"``).
        backend: ``local`` or ``ray`` (Ray tasks of one CPU each; ``ray_address`` None starts a local Ray, and
            Ray's cluster sets the parallelism, not ``workers``).
        progress: a tqdm bar over the jobs.
    """
    if backend not in BACKENDS:
        raise SaltorchError(f"--backend: got {backend!r}, allowed: {', '.join(BACKENDS)}")
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise SaltorchError(f"--workers: got {workers!r}, allowed: an integer >= 1")
    if backend == "ray":
        _import_ray()  # fail before anything runs
    rows: dict[int, Row] = {}
    pending = []
    for index, job in enumerate(jobs):
        row = _finished_row(job) if is_finished(job) else None
        if row is None:
            pending.append(index)
        else:
            rows[index] = row
    with tqdm(total=len(jobs), initial=len(jobs) - len(pending), desc="jobs", unit="job", disable=not progress) as bar:

        def record(index: int, row: Row) -> None:
            rows[index] = row
            bar.set_postfix_str(f"{row.tracker}/{row.clip}" + (" failed" if row.status == FAILED else ""), refresh=False)
            bar.update()

        if backend == "ray":
            _run_ray(pending, list(jobs), ray_address, record)
        else:
            _run_local(pending, list(jobs), workers, record)
    return [rows[index] for index in range(len(jobs))]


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


def evaluate_trackers(
    clips_dir: str | Path,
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
) -> list[Row]:
    """Every tracker on every clip under ``clips_dir`` (see the module docstring), then :func:`summarise`.

    Returns:
        One :class:`Row` per tracker and clip, tracker-major, clips in natural name order.

    Raises:
        SaltorchError: bad input (folder, tracker, config, backend), before anything runs. A job that raises
            does not raise here: its row says ``failed``.
    """
    folders = find_clips(clips_dir)
    jobs = plan_jobs(folders, resolve_trackers(trackers), out, config, overrides, max_frames)
    out = Path(out)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as error:
        raise SaltorchError(f"--out {out}: cannot create it ({error.strerror})") from None
    rows = run_jobs(jobs, workers, backend, ray_address, progress)
    summarise(rows, out, plots=plots)
    return rows


# -- tables and plots -------------------------------------------------------------------------------------


def _cell(value: float | None, digits: int) -> str:
    if value is None:
        return ""
    return "inf" if math.isinf(value) else f"{value:.{digits}f}"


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


def tracker_means(rows: Sequence[Row]) -> dict[str, dict]:
    """Per tracker (in first-seen order): the number of clips scored and the mean of each score over them,
    and the mean success and precision curves (``None`` when no clip was scored)."""
    means = {}
    for name in dict.fromkeys(row.tracker for row in rows):
        mine = [row for row in rows if row.tracker == name]
        scored = [row for row in mine if row.status == SCORED]
        means[name] = {
            "clips": len(mine),
            "scored": len(scored),
            "auc": _mean(r.auc for r in scored),
            "precision_20": _mean(r.precision_20 for r in scored),
            "center_error": _mean(r.center_error for r in scored),
            "fps": _mean(r.fps for r in mine),
            "success": torch.stack([r.success for r in scored]).mean(0) if scored else None,
            "precision": torch.stack([r.precision for r in scored]).mean(0) if scored else None,
        }
    return means


def summary_markdown(rows: Sequence[Row]) -> str:
    """Means per tracker, the per-clip table (success AUC and precision at 20 px) and a note per row that has
    one (no score possible, failed)."""
    means = tracker_means(rows)
    clips = list(dict.fromkeys(row.clip for row in rows))
    lines = [
        "| tracker | clips scored | mean AUC | mean precision@20 | mean centre error (px) | mean fps |",
        "|---|---|---|---|---|---|",
    ]
    for name, m in means.items():
        lines.append(f"| {name} | {m['scored']} of {m['clips']} | {_cell(m['auc'], 3)} | {_cell(m['precision_20'], 3)} "
                     f"| {_cell(m['center_error'], 1)} | {_cell(m['fps'], 1)} |")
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
        lines.append(f"| {clip} | " + " | ".join(cells) + " |")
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


def summarise(rows: Sequence[Row], out: str | Path, plots: bool = True) -> None:
    """Write ``summary.csv``, ``summary.md``, ``errors.csv`` (header only when nothing failed) and, with
    ``plots``, ``success.png`` and ``precision.png`` (per tracker, the mean curve over its scored clips)."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    write_text(out / "summary.csv", summary_csv(rows))
    write_text(out / "summary.md", summary_markdown(rows))
    write_text(out / "errors.csv", errors_csv(rows))
    if plots:
        means = tracker_means(rows)
        plot_success_comparison(out / "success.png", {n: m["success"] for n, m in means.items() if m["scored"]})
        plot_precision_comparison(out / "precision.png", {n: m["precision"] for n, m in means.items() if m["scored"]})


# -- command line -----------------------------------------------------------------------------------------


def build_parser(prog: str = "python -m saltorch.evaluate", clips: Path | None = None, trackers: str | None = None):
    """The command line of :func:`main`; ``clips`` and ``trackers`` give defaults (else they are required)."""
    parser = argparse.ArgumentParser(prog=prog, description=__doc__.splitlines()[0])
    add_arguments(parser, clips=REQUIRED if clips is None else clips, trackers=REQUIRED if trackers is None else trackers,
                  out=True, config="config YAML of the tracker 'saltorch' (default: defaults)", max_frames=None,
                  workers=1)
    parser.add_argument("--backend", choices=BACKENDS, default="local")
    parser.add_argument("--ray-address", default=None, help="Ray cluster address (default: start a local Ray)")
    return add_arguments(parser, quiet="no progress bar", overrides="overrides of every saltorch config")


def evaluate_from_args(args: argparse.Namespace) -> list[Row]:
    """:func:`evaluate_trackers` on a parsed command line of :func:`build_parser`."""
    return evaluate_trackers(
        args.clips, args.trackers, args.out, config=args.config, overrides=args.overrides,
        max_frames=args.max_frames, workers=args.workers, backend=args.backend,
        ray_address=args.ray_address, progress=not args.quiet,
    )


def report(rows: Sequence[Row], out: Path) -> int:
    """Print the per-tracker means and where the results are; the exit code: 1 (with one line naming them)
    when jobs failed, else 0."""
    print(summary_markdown(rows).split("\n\n")[0])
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
