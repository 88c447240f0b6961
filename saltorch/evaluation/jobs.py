"""Jobs of an evaluation: which trackers (:class:`TrackerSpec`) on which clips (:func:`find_clips`), one
job per pair (:class:`Job`, :func:`plan_jobs`), and one job run and scored (:func:`run_job`, a :class:`Row`).

A job is finished when its ``<tracker>/<clip>.txt`` and ``<clip>.json`` are both whole; :func:`run_job` then
scores the saved boxes instead of tracking again. Jobs and rows pickle, so worker processes and Ray run them.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import re
import traceback
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import torch

from saltorch.config import Config, dump_config, load_config, named_configs, parse_override
from saltorch.data import Clip, open_clip, read_groundtruth, write_groundtruth
from saltorch.data.datasets import LAYOUT_SUMMARY, detect_layout, find_sequences
from saltorch.errors import ConfigError, SaltorchError
from saltorch.evaluation.experiment import (
    at_least,
    available_cores,
    set_threads,
)
from saltorch.evaluation.metrics import evaluate, precision_curve, success_curve
from saltorch.outputs import write_text
from saltorch.tracking.protocol import (
    BadStartBox,
    StartBoxRequired,
    check_clip_start_box,
)
from saltorch.tracking.registry import (
    SALTORCH,
    TRACKERS,
    build_tracker,
    is_user_tracker,
    run_tracker,
    takes_config,
    tracker_factory,
)

__all__ = [
    "FAILED",
    "SCORED",
    "SKIPPED",
    "UNSCORED",
    "Job",
    "Row",
    "TrackerSpec",
    "WITHOUT_CONFIG_KEYS",
    "find_clips",
    "is_finished",
    "open_job_clip",
    "plan_jobs",
    "resolve_tracker",
    "resolve_trackers",
    "run_job",
    "score_job",
    "track",
]

# Row.status: scored; tracked but no ground truth to score against; not run (a comparison tracker without a
# start box); raised
SCORED, UNSCORED, SKIPPED, FAILED = "scored", "unscored", "skipped", "failed"
# -- trackers and jobs ------------------------------------------------------------------------------------


@dataclass(frozen=True)
class TrackerSpec:
    """A tracker to evaluate: ``name`` (its folder and its name in tables), ``factory`` (a key of
    :data:`~saltorch.tracking.registry.TRACKERS` or a user's ``pkg.module:Class``), ``config_path``, the config YAML
    it is given (``None``: the run's config), and ``overrides``, ``key.sub=value`` of its own, applied after the
    run's."""

    name: str
    factory: str = SALTORCH
    config_path: str | None = None
    overrides: tuple[str, ...] = ()


# what bears on the track of a tracker built without the config (see Job)
WITHOUT_CONFIG_KEYS = ("data.max_side", "data.start_shift")
_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.+-]*")


def resolve_tracker(spec: str | TrackerSpec) -> TrackerSpec:
    """The tracker a ``--trackers`` item names: a registry name, a saltorch config YAML or the name of one that
    ships with saltorch (:func:`~saltorch.config.named_configs`, e.g. ``target_aware``), or ``pkg.module:Class``
    (imported and checked here, so a bad one stops the run before anything is tracked).

    ``NAME=ITEM`` gives it a name of its own, and ``NAME=ITEM@key.sub=value@...`` overrides of its own, so that
    one run holds one tracker at several settings (CSRT at two working sizes, a config at three seeds):
    ``csrt_own_size=csrt@data.max_side=640``, ``target_aware_seed1=target_aware@seed=1``. A tracker built
    without the config takes only the overrides that bear on its track (:data:`WITHOUT_CONFIG_KEYS`).

    Raises:
        SaltorchError: the item is none of these (the message lists the valid names), names a YAML file that
            does not exist, or a class that does not import or lacks ``init`` or ``step``; overrides without a
            name of their own, a name that is not a folder name, an override that is not ``key=value`` or does
            not bear on the tracker.
    """
    if isinstance(spec, TrackerSpec):
        return spec
    text = str(spec).strip()
    head, *overrides = text.split("@")
    if ("=" in head or overrides) and not Path(text).expanduser().is_file():
        return _named_tracker(text, head, overrides)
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
    named = named_configs()
    if text in named:
        return TrackerSpec(named[text].stem, config_path=str(named[text]))
    shown = ([name for name in named if "/" not in name]
             + sorted({f"{name.split('/')[0]}/..." for name in named if "/" in name}))
    raise SaltorchError(
        f"--trackers: unknown tracker {text!r}, allowed: {', '.join(TRACKERS)}, "
        f"a class as pkg.module:Class, the path of a saltorch config YAML or a named config ({', '.join(shown)})"
    )


def _named_tracker(text: str, head: str, overrides: list[str]) -> TrackerSpec:
    """``NAME=ITEM@key=value@...`` (see :func:`resolve_tracker`)."""
    if "=" not in head:
        raise SaltorchError(f"--trackers: {text}: a tracker with overrides needs a name of its own, "
                            f"NAME={text}")
    name, item = (part.strip() for part in head.split("=", 1))
    if not _NAME.fullmatch(name):
        raise SaltorchError(f"--trackers: {text}: the name {name!r} is not allowed: letters, digits and _ . + - "
                            f"(it is a folder's name), starting with a letter or digit")
    base = resolve_tracker(item)
    for override in overrides:
        try:
            key, _ = parse_override(override)
        except ConfigError:
            raise SaltorchError(f"--trackers: {text}: override {override!r} is not key.sub=value") from None
        if not takes_config(tracker_factory(base.factory)) and key not in WITHOUT_CONFIG_KEYS:
            raise SaltorchError(f"--trackers: {text}: {item} is built without a saltorch config: only "
                                f"{' and '.join(WITHOUT_CONFIG_KEYS)} bear on its track, not {key}")
    return dataclasses.replace(base, name=name, overrides=(*base.overrides, *overrides))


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
        raise SaltorchError(
            f"--clip-list {path}: cannot read it ({getattr(error, 'strerror', None) or error})"
        ) from None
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

    ``factory`` builds the tracker (see :func:`saltorch.tracking.registry.build_tracker`) from ``config``
    (``tracker.init`` forced to ``groundtruth``); of a tracker built without the config only
    :data:`WITHOUT_CONFIG_KEYS` count (``data.max_side`` and ``data.start_shift``: :attr:`fingerprint`).
    Results go to ``<result>.txt`` and ``<result>.json``.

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
            if any(self.config.data.start_shift):  # (only then: the fingerprints of unshifted results stay)
                what["start_shift"] = list(self.config.data.start_shift)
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

    def forced(own: Sequence[str] = ()) -> list[str]:  # the tracker's own overrides after the run's
        return [*overrides, *own, *([] if threads is None else [f"threads={threads}"]), "tracker.init=groundtruth"]

    base = load_config(config, forced())
    jobs = []
    for tracker in resolve_trackers(list(trackers)):
        if tracker.config_path is None and not tracker.overrides:
            tracker_config = base
        else:
            path = config if tracker.config_path is None else tracker.config_path
            try:
                tracker_config = load_config(path, forced(tracker.overrides))
            except ConfigError as error:
                raise ConfigError(f"--trackers {tracker.name}: {error}") from None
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


class BoxTooSmall(SaltorchError):
    """The start box is smaller than the tracker's ``min_box_side``: the job is skipped (see
    :mod:`saltorch.tracking.baselines`)."""


def track(job: Job, clip: Clip) -> tuple[torch.Tensor, list[float], str]:
    """Track ``clip`` with a fresh tracker of the job: boxes ``(T, 4)`` in its working pixels, seconds per
    frame, and what the track started from (``groundtruth``, or ``saliency`` on a clip without a first box:
    the tracker's own detection).

    Raises:
        StartBoxRequired: the clip has no first box and the tracker cannot find the object itself.
        BadStartBox: the first ground-truth box is one no tracker can start from (zero area, outside the frame,
            1 px a side: :func:`saltorch.tracking.protocol.check_start_box`), naming its file and line.
        BoxTooSmall: the start box's shorter side (working pixels) is under the tracker's ``min_box_side``.
    """
    box = clip.start_box(job.config.data.start_shift)  # frame 1's true box (None: none there)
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
    note = ("started from its own detection (no ground-truth box on frame 1)" if record.get("start") == "saliency"
            else "")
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
                       note=f"{job.tracker} cannot start on {job.clip}: no ground-truth box on frame 1, "
                            "no score possible")
        except (BoxTooSmall, BadStartBox) as error:
            return Row(job.tracker, job.clip, status=SKIPPED, note=str(error), ran=True)
        job.boxes_path.parent.mkdir(parents=True, exist_ok=True)
        job.record_path.unlink(missing_ok=True)  # an old record must not vouch for the new boxes
        write_groundtruth(job.boxes_path, clip.to_native(boxes))
        # the boxes depend on the thread count and on the vector unit torch's kernels were built for (AVX2 and
        # AVX-512 round sums differently): both are recorded beside them
        record = {"tracker": job.tracker, "clip": job.clip, "frames": len(seconds), "start": start,
                  "fingerprint": job.fingerprint, "threads": threads,
                  "cpu_capability": torch.backends.cpu.get_cpu_capability(), "seconds": [float(s) for s in seconds]}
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


def finished_row(job: Job) -> Row | None:
    """The row of a finished job, None when its result no longer fits the clip (then it is run again)."""
    try:
        return score_job(job)
    except Exception:
        return None


