"""Running an evaluation: many jobs on local worker processes (optionally one process a job, with a timeout) or
on Ray, the thread count of each job, the output folder's lock and checks, and :func:`evaluate_trackers`,
which plans, runs and summarises one evaluation (what ``python -m saltorch.evaluate`` runs).
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import math
import multiprocessing
import multiprocessing.connection
import pickle
import sys
import time
from collections.abc import Hashable, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path

import torch
from tqdm import tqdm

from saltorch.data import read_groundtruth
from saltorch.errors import SaltorchError
from saltorch.evaluation.experiment import (
    available_cores,
    threads_per_worker,
)
from saltorch.evaluation.jobs import (
    FAILED,
    SKIPPED,
    UNSCORED,
    Job,
    Row,
    TrackerSpec,
    find_clips,
    finished_row,
    is_finished,
    open_job_clip,
    plan_jobs,
    resolve_trackers,
    run_job,
)
from saltorch.evaluation.metrics import evaluate, precision_curve, success_curve
from saltorch.evaluation.results import summarise
from saltorch.outputs import FolderBusy, file_lock, write_text
from saltorch.tracking.registry import (
    takes_config,
    tracker_factory,
)

__all__ = [
    "BACKENDS",
    "evaluate_trackers",
    "oversubscription",
    "run_job_groups",
    "run_jobs",
    "stop_pool",
    "with_threads",
]

BACKENDS = ("local", "ray")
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
        stop_pool(executor)
        raise
    executor.shutdown(wait=True)


def stop_pool(executor: ProcessPoolExecutor) -> None:
    """End a process pool's workers now (terminated, joined, killed if they linger) and drop its queued work:
    what a run interrupted in its parent does, so that no worker goes on with the jobs queued to it."""
    processes = list((getattr(executor, "_processes", None) or {}).values())
    for process in processes:
        process.terminate()
    _wait_for(processes)
    executor.shutdown(wait=False, cancel_futures=True)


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
            own (no ``--threads``) gets :func:`~saltorch.evaluation.experiment.threads_per_worker` (``max(1, cores //
            workers)``; 1 on Ray, whose tasks take one CPU each); a saltorch config's job runs at its
            ``threads`` whatever the workers, so that its boxes stay the same, with a warning on stderr when
            the workers' threads together exceed the cores (:func:`oversubscription`).
        backend: ``local`` or ``ray`` (Ray tasks of one CPU each; ``ray_address`` None starts a local Ray, and
            Ray's cluster sets the parallelism, not ``workers``).
        progress: a tqdm bar over the jobs.
        job_timeout: seconds a job may run (None: no limit); with a limit every job runs in a process of its
            own (the start of a process per job: a few seconds each), one still running then is killed and
            recorded as failed, and the run goes on (local backend only).

    An interruption (Ctrl-C, SIGTERM through :func:`saltorch.evaluation.experiment.run_command`) ends every worker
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
        row = finished_row(job) if is_finished(job) else None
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
            bar.set_postfix_str(f"{row.tracker}/{row.clip}" + (" failed" if row.status == FAILED else ""),
                                refresh=False)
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
    :func:`~saltorch.evaluation.experiment.threads_per_worker` of ``workers`` on the local backend, 1 on Ray (a task
    takes one CPU). It counts for the trackers built without the config only (:attr:`Job.thread_count`)."""
    spare = 1 if backend == "ray" else threads_per_worker(workers)
    return [job if job.threads is not None else dataclasses.replace(job, threads=spare) for job in jobs]


def oversubscription(jobs: Sequence[Job], workers: int, cores: int | None = None) -> str | None:
    """The warning when ``workers`` parallel jobs of these would run more threads than ``cores`` (default
    :func:`~saltorch.tracking.cores.available_cores`), naming who and what fits; None when they fit. Too many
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


