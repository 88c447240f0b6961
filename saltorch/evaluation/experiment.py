"""Experiment plumbing: what saltorch's command lines and experiment scripts share.

- where the shared real data lives (:data:`SHARED_DATA`, :data:`TRACKING_CLIPS`, :data:`ECSSD`);
- the arguments every script spells the same way (``--clips``, ``--out``, ``--max-frames``, ``--workers``,
  ``--threads``, ``--trackers``, ``--config``, ``--quiet`` and the ``key.sub=value`` overrides), added by
  :func:`add_arguments` or, for the tracking experiments, :func:`experiment_parser`;
- :func:`command`, the one way a ``main`` turns a user's mistake into one line and exit 2, and Ctrl-C into
  exit 130;
- the end of an experiment: :func:`left_out_notes`, :func:`failure_message`, :func:`publish_experiment`.

Each experiment script then keeps only its own question (its variants, its table, its figure).
"""

from __future__ import annotations

import argparse
import functools
import signal
import sys
import threading
from collections.abc import Callable, Iterable, Sequence
from pathlib import Path

import cv2
import torch

from saltorch.errors import SaltorchError
from saltorch.evaluation.viz import save_figure
from saltorch.outputs import write_text
from saltorch.tracking.cores import available_cores

__all__ = [
    "ECSSD", "OMIT", "REQUIRED", "RESUMES", "RESUMES_CLIPS", "SHARED_DATA", "TRACKING_CLIPS", "add_arguments",
    "Terminated", "at_least", "command", "experiment_parser", "failure_message", "left_out_notes", "publish_experiment",
    "markdown_table", "report_failures", "run_command", "write_figure", "scored_note", "set_threads",
    "available_cores", "threads_per_worker", "THREADS_HELP",
]

SHARED_DATA = Path(__file__).resolve().parents[3] / "shared" / "data"
"""The shared real data, ``../shared/data`` beside the repository."""
TRACKING_CLIPS = SHARED_DATA / "tracking"
"""The annotated OTB clip folders: every tracking script's default ``--clips``."""
ECSSD = SHARED_DATA / "saliency" / "ECSSD"
"""The salient-object images (``images/``) and masks (``masks/``)."""

THREADS_HELP = "torch and OpenCV threads (default: torch's)"

RESUMES = "finished jobs are kept, the same command resumes"
RESUMES_CLIPS = "finished clips and jobs are kept, the same command resumes"

OMIT = object()
"""For :func:`add_arguments`: leave this argument out (the default of every argument)."""
REQUIRED = object()
"""For :func:`add_arguments`: the argument has no default and must be given."""


def add_arguments(
    parser: argparse.ArgumentParser,
    *,
    clips=OMIT,
    out: bool = False,
    max_frames=OMIT,
    frames_help: str = "track only the first N frames of each clip",
    workers=OMIT,
    threads: bool | str = False,
    trackers=OMIT,
    config: str | None = None,
    quiet: str | None = None,
    overrides: str | None = None,
) -> argparse.ArgumentParser:
    """Add the shared arguments that are asked for, each spelt and typed the same in every command; returns
    ``parser``. An argument given :data:`OMIT` (the default) is left out.

    Args:
        clips: ``--clips`` (a folder of OTB clip folders): its default path, or :data:`REQUIRED`.
        out: ``--out`` (required).
        max_frames: ``--max-frames``: its default (None: the whole clip), helped by ``frames_help``.
        workers: ``--workers``: its default (1: in this process).
        threads: ``--threads N`` (an integer >= 1: torch's intra-op and OpenCV's threads, see :func:`set_threads`):
            True, or its help text, saying what the command does without it (default :data:`THREADS_HELP`).
        trackers: ``--trackers``: its default, or :data:`REQUIRED`; the help lists
            :data:`~saltorch.tracking.registry.TRACKERS`.
        config: ``--config`` with this help; None leaves it out.
        quiet: ``--quiet`` with this help; None leaves it out.
        overrides: the positional ``key.sub=value`` config overrides, with this help; None leaves them out.

    >>> parser = add_arguments(argparse.ArgumentParser(), clips=REQUIRED, out=True, max_frames=None, workers=1)
    >>> args = parser.parse_args(["--clips", "clips", "--out", "o", "--max-frames", "5"])
    >>> args.clips, args.out, args.max_frames, args.workers
    (PosixPath('clips'), PosixPath('o'), 5, 1)
    """
    if clips is not OMIT:
        parser.add_argument("--clips", type=Path, default=None if clips is REQUIRED else clips,
                            required=clips is REQUIRED,
                            help="folder of OTB clip folders (or a clip folder; several: A,B)")
    if out:
        parser.add_argument("--out", type=Path, required=True)
    if max_frames is not OMIT:
        parser.add_argument("--max-frames", type=int, default=max_frames, help=frames_help)
    if workers is not OMIT:
        parser.add_argument("--workers", type=int, default=workers, help="worker processes (1: in this process)")
    if threads:
        parser.add_argument("--threads", type=int, default=None, metavar="N",
                            help=threads if isinstance(threads, str) else THREADS_HELP)
    if trackers is not OMIT:
        from saltorch.tracking.registry import TRACKERS  # the registry imports every tracker: only when asked

        parser.add_argument("--trackers", default=None if trackers is REQUIRED else trackers,
                            required=trackers is REQUIRED,
                            help=f"comma-separated: {', '.join(TRACKERS)}, pkg.module:Class or config YAML paths; "
                                 f"NAME=TRACKER names one, NAME=TRACKER@key.sub=value@... gives it overrides of "
                                 f"its own (csrt_own_size=csrt@data.max_side=640)")
    if config is not None:
        parser.add_argument("--config", default=None, help=config)
    if quiet is not None:
        parser.add_argument("--quiet", action="store_true", help=quiet)
    if overrides is not None:
        parser.add_argument("overrides", nargs="*", metavar="key.sub=value", help=overrides)
    return parser


SALTORCH_CONFIG = "config YAML of the tracker 'saltorch' (default: defaults)"


def experiment_parser(prog: str, description: str, *, max_frames: int, frames_help: str = "first N frames of each clip",
                      trackers=OMIT, config: bool = True,
                      overrides: str = "overrides of the saltorch config") -> argparse.ArgumentParser:
    """The parser of a tracking experiment: ``--clips`` (default :data:`TRACKING_CLIPS`), ``--out``,
    ``--max-frames``, ``--workers`` (default 2), ``--trackers`` when given a default, ``--config`` unless
    ``config`` is False, ``--quiet`` and the overrides; defaults shown in ``--help``. The script adds its own."""
    parser = argparse.ArgumentParser(prog=prog, description=description,
                                     formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    return add_arguments(parser, clips=TRACKING_CLIPS, out=True, max_frames=max_frames, frames_help=frames_help,
                         workers=2, trackers=trackers, config=SALTORCH_CONFIG if config else None,
                         quiet="no progress bars", overrides=overrides)


def at_least(value: int | None, minimum: int, option: str) -> None:
    """Raise ``SaltorchError("<option>: got <value>, allowed: an integer >= <minimum>")`` when ``value`` is
    below ``minimum`` (None passes: the option was left out)."""
    if value is not None and value < minimum:
        raise SaltorchError(f"{option}: got {value}, allowed: an integer >= {minimum}")


def set_threads(threads: int | None) -> None:
    """Apply ``--threads`` to torch's intra-op pool and to OpenCV's (None: leave both as they are).

    OpenCV gets the count too: its own pool defaults to every core, and beside torch's it oversubscribes them
    (the comparison trackers, the OpenCV flow back end, video decoding run in it).
    """
    at_least(threads, 1, "--threads")
    if threads is not None:
        torch.set_num_threads(threads)
        cv2.setNumThreads(threads)


def threads_per_worker(workers: int, cores: int | None = None) -> int:
    """The threads each of ``workers`` parallel jobs gets by default so that together they fill ``cores``
    (default :func:`available_cores`) without oversubscribing them: ``max(1, cores // workers)``.

    >>> threads_per_worker(1, 16), threads_per_worker(3, 16), threads_per_worker(4, 2)
    (16, 5, 1)
    """
    cores = available_cores() if cores is None else cores
    return max(1, cores // max(1, workers))


class Terminated(KeyboardInterrupt):
    """SIGTERM, raised in the main thread by :func:`run_command`'s handler: a ``KeyboardInterrupt``, so every
    clean-up that Ctrl-C runs (ending worker processes, removing half-written files) runs for it too."""


def _terminate(signum, frame):
    signal.signal(signal.SIGTERM, signal.SIG_IGN)  # one is enough: the clean-up must not be cut short
    raise Terminated()


def run_command(body: Callable[[], int], interrupted: str = RESUMES) -> int:
    """Run a command line's ``body`` and return its exit code; a :class:`~saltorch.errors.SaltorchError` (the
    user's mistake) becomes ``saltorch: error: <message>`` on stderr and exit 2, Ctrl-C
    ``saltorch: interrupted; <interrupted>`` and exit 130, SIGTERM (turned into :class:`Terminated` while the
    body runs, in the main thread) ``saltorch: terminated (SIGTERM); <interrupted>`` and exit 143. Anything else is a bug
    and keeps its traceback."""
    previous = None
    if threading.current_thread() is threading.main_thread():
        previous = signal.signal(signal.SIGTERM, _terminate)
    try:
        return body()
    except SaltorchError as error:
        print(f"saltorch: error: {error}", file=sys.stderr)
        return 2
    except Terminated:
        print(f"saltorch: terminated (SIGTERM); {interrupted}", file=sys.stderr)
        return 143
    except KeyboardInterrupt:
        print(f"saltorch: interrupted; {interrupted}", file=sys.stderr)
        return 130
    finally:
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)


def command(interrupted: str = RESUMES) -> Callable[[Callable[..., int]], Callable[..., int]]:
    """Decorate a command line's ``main`` with :func:`run_command`.

    >>> @command("nothing was written")
    ... def main(argv=None):
    ...     raise SaltorchError("--clips x: does not exist")
    >>> import contextlib, io
    >>> with contextlib.redirect_stderr(io.StringIO()) as err:
    ...     code = main()
    >>> code, err.getvalue()
    (2, 'saltorch: error: --clips x: does not exist\\n')
    """

    def wrap(main: Callable[..., int]) -> Callable[..., int]:
        @functools.wraps(main)
        def guarded(*args, **kwargs) -> int:
            return run_command(lambda: main(*args, **kwargs), interrupted)

        return guarded

    return wrap


# -- the end of an experiment ---------------------------------------------------------------------------------
# rows are saltorch.evaluation.jobs.Row: read through their status only, so this module needs no import of the runner


def failure_message(rows: Sequence) -> str | None:
    """One line naming the failed jobs, None when none failed."""
    failed = [row for row in rows if row.failed]
    if not failed:
        return None
    named = "; ".join(f"{row.tracker}/{row.clip} ({row.note})" for row in failed[:5])
    more = f"; and {len(failed) - 5} more" if len(failed) > 5 else ""
    return f"{len(failed)} of {len(rows)} jobs failed: {named}{more} (see errors.csv; a rerun retries them)"


def report_failures(rows: Sequence) -> int:
    """Print :func:`failure_message` as ``saltorch: error: ...`` and return 1 when jobs failed, else 0."""
    message = failure_message(rows)
    if message:
        print(f"saltorch: error: {message}", file=sys.stderr)
        return 1
    return 0


def left_out_notes(rows: Sequence, heading: str = "Left out:") -> list[str]:
    """Markdown lines naming the jobs that were not scored (and why), after a blank line; none when all were."""
    left_out = [row for row in rows if not row.scored]
    if not left_out:
        return []
    return ["", heading, ""] + [f"- {r.tracker} / {r.clip}: {r.status} ({r.note})" for r in left_out]


def markdown_table(header: Sequence[str], rows: Iterable[Sequence[str]]) -> list[str]:
    """The lines of a Markdown table: the header, the rule, a line per row of cells.

    >>> markdown_table(["tracker", "AUC"], [["saltorch", "0.612"], ["kcf", ""]])
    ['| tracker | AUC |', '|---|---|', '| saltorch | 0.612 |', '| kcf |  |']
    """
    return ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)] + ["| " + " | ".join(cells) + " |"
                                                                            for cells in rows]


def clip_names(clips: Path, names: str | None = None) -> list[str]:
    """The clips a script tracks: the comma-separated ``names`` (``--names``), each a folder of ``clips``
    (``--clips``), or every folder of it with a ``groundtruth_rect.txt``. Raises :class:`SaltorchError`
    naming the option when ``clips`` is not a folder, holds no such clip, or lacks a name."""
    if not clips.is_dir():
        raise SaltorchError(f"--clips: {clips} is not a folder")
    found = names.split(",") if names else sorted(
        path.name for path in clips.iterdir() if (path / "groundtruth_rect.txt").is_file())
    if not found:
        raise SaltorchError(f"--clips: {clips} has no clip with a groundtruth_rect.txt")
    missing = [name for name in found if not (clips / name).is_dir()]
    if missing:
        raise SaltorchError(f"--names: no clip {', '.join(missing)} in {clips}")
    return found


def print_table(table: str, out: Path | None = None) -> int:
    """The end of a script that reads runs and prints one Markdown ``table``: printed, and written to ``out``
    (atomically) where given; exit code 0."""
    print(table, end="")
    if out is not None:
        write_text(out, table)
    return 0


def scored_note(entry: dict) -> str:
    """`` [k of n clips]`` for a table entry whose ``clips_scored`` is short of its ``clips``, else ``""``.

    >>> scored_note({"clips_scored": 2, "clips": 3}), scored_note({"clips_scored": 3, "clips": 3})
    (' [2 of 3 clips]', '')
    """
    return f" [{entry['clips_scored']} of {entry['clips']} clips]" if entry["clips_scored"] < entry["clips"] else ""


def write_figure(figure, path: Path) -> None:
    """An experiment's ``figure.png``: laid out tight, written atomically at 80 dpi, closed."""
    figure.tight_layout()
    save_figure(figure, path, dpi=80)


def publish_experiment(out: Path, table_csv: str, markdown: str, plot: Callable[[Path], None], rows: Sequence,
                       summary: str | None = None, left_out: str | None = "Left out:") -> int:
    """The end of every experiment script: ``table.csv``, ``table.md`` (``markdown`` then, under the heading
    ``left_out``, the :func:`left_out_notes` of ``rows``; None: no notes) and ``figure.png`` into ``out``, all
    atomically; the summary printed (default: the Markdown without the notes); and the exit code: 1, with one
    line naming them, when jobs failed, else 0."""
    notes = left_out_notes(rows, left_out) if left_out is not None else []
    markdown = "\n".join([markdown.removesuffix("\n"), *notes]) + "\n"
    write_text(out / "table.csv", table_csv)
    write_text(out / "table.md", markdown)
    plot(out / "figure.png")
    print(summary if summary is not None else markdown.split("\n\nLeft out")[0])
    print(f"-> {out}")
    return report_failures(rows)
