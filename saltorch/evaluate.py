"""Several trackers on a folder of annotated clips, scored the OTB way.

    python -m saltorch.evaluate (--clips DIR[,DIR...] | --clip-list FILE) --trackers saltorch,camshift,kcf
                                --out DIR [--config YAML] [--max-frames N] [--workers W] [--job-timeout SECONDS]
                                [--threads N] [--backend local|ray] [--ray-address ADDR] [--results NAME=DIR ...]
                                [--overwrite] [key.sub=value ...]

``--clips`` takes a folder of clip folders or a clip folder, several comma-separated; ``--clip-list`` a text
file of clip folders, one a line (relative to the file's folder, or absolute).

A tracker is a name of the registry :data:`saltorch.tracking.registry.TRACKERS` (``saltorch``: the defaults, or
``--config``; the comparison trackers), the path of a saltorch config YAML (saltorch with that config, named
by its file stem), or a user's class as ``pkg.module:Class`` (importable; it follows
:class:`saltorch.tracking.protocol.Tracker`; built with the config when its constructor's first parameter is named
``config``, else with no arguments; named ``pkg.module.Class``). The evaluation knows trackers only through
that protocol. The ``key.sub=value`` overrides apply to every saltorch config; its ``data.max_side`` sets the
working size of every tracker. ``NAME=TRACKER`` names a tracker, and ``NAME=TRACKER@key.sub=value@...`` gives it
overrides of its own, after those (so that one run holds CSRT at two working sizes, a config at three seeds:
``csrt_own_size=csrt@data.max_side=640``, ``target_aware_seed1=target_aware@seed=1``; a comparison tracker takes
``data.max_side`` and ``data.start_shift`` alone). Every tracker starts from the clip's first ground-truth box
(the config it is given says ``tracker.init: groundtruth``); on a clip without one it gets ``init(frame, None)`` (and
``tracker.init: saliency``): saltorch starts from its own detection and its track is not scored, and a
tracker that cannot find the object itself (it raises :class:`~saltorch.tracking.protocol.StartBoxRequired`, as the
comparison trackers do) is not run there.

Out, per job (one tracker on one clip): ``<out>/<tracker>/<clip>.txt`` (the boxes, OTB text in the original
frames' pixels) and ``<clip>.json`` (seconds per frame and what made the track), the latter written last, so a
job counts as finished only when both are whole; a rerun skips finished jobs and redoes the rest (also those
made with another config). At the end: ``summary.csv`` (``tracker,clip,auc,precision_20,center_error,fps``,
cells empty where no score is possible), ``summary.md`` (means per tracker, the per-clip table, notes),
``errors.csv`` (jobs that raised) and the OTB ``success.png`` and ``precision.png``. A job that raises is
recorded and the others go on; the run then exits 1 naming the failed jobs. ``--job-timeout`` stops a job
that runs longer (each job then runs in a process of its own) and records it as failed; a comparison tracker
whose start box is under its ``min_box_side`` (:mod:`saltorch.tracking.baselines`) is skipped, with a line saying so.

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
import sys
from collections.abc import Sequence
from pathlib import Path

from saltorch.evaluation.experiment import REQUIRED, RESUMES, add_arguments, command, report_failures
from saltorch.evaluation.jobs import SKIPPED, Row
from saltorch.evaluation.results import summary_markdown
from saltorch.evaluation.runner import BACKENDS, evaluate_trackers

__all__ = ["build_parser", "evaluate_from_args", "main", "report", "skip_lines"]

THREADS = ("torch and OpenCV threads of every job; in a saltorch config the override threads=N (default: each "
           "config's threads, and max(1, cores // workers) for the comparison trackers)")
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
    sys.exit(main())
