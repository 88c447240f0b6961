"""Timing shared by the benchmark scripts: cases run interleaved, round after round, so that a change in the
machine's load hits all of them alike; the ``--threads`` option of the scripts that take no other (and
``--rounds`` beside it), and the ``--rounds`` option of those on whole dev clips."""

from __future__ import annotations

import argparse
import os
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path

import torch


def parse_threads(description: str) -> int:
    """Parse a benchmark's command line, whose only option is ``--threads`` (default: torch's count), set
    torch's intra-op threads to it and return it."""
    return _parse_threads(argparse.ArgumentParser(description=description)).threads


def parse_threads_and_rounds(description: str, rounds: int) -> tuple[int, int]:
    """:func:`parse_threads` with a ``--rounds`` option as well (default ``rounds``): ``(threads, rounds)``."""
    parser = argparse.ArgumentParser(description=description)
    parser.add_argument("--rounds", type=int, default=rounds, help="rounds of the interleaved runs")
    options = _parse_threads(parser)
    if options.rounds < 1:
        parser.error(f"--rounds: expected at least 1, got {options.rounds}")
    return options.threads, options.rounds


def _parse_threads(parser: argparse.ArgumentParser) -> argparse.Namespace:
    parser.add_argument("--threads", type=int, default=torch.get_num_threads())
    options = parser.parse_args()
    torch.set_num_threads(options.threads)
    return options


def parse_rounds(description: str, clips_folder: Path, clips: Sequence[str]) -> int | None:
    """Parse the command line of a benchmark on whole dev clips, whose only option is ``--rounds`` (default 8),
    and return it; None, said on stderr, where one of ``clips`` is not in ``clips_folder``."""
    parser = argparse.ArgumentParser(description=description)
    parser.add_argument("--rounds", type=int, default=8, help="rounds of the runs")
    rounds = parser.parse_args().rounds
    missing = [name for name in clips if not (clips_folder / name).is_dir()]
    if missing:
        print(f"{clips_folder}: {', '.join(missing)} not there (../shared/data): nothing to measure", file=sys.stderr)
        return None
    return rounds


def interleaved_times(
    cases: dict[str, tuple[Callable[[], object], int]], repeats: int
) -> tuple[dict[str, list[float]], float, float]:
    """Run every case once to warm up, then ``repeats`` rounds of all cases.

    Args:
        cases: ``name: (callable, items it handles)``; a time is divided by the items (frames, frame pairs).

    Returns:
        Milliseconds per item of every round for each case, and the 1-minute load average before and after.
    """
    for run, _ in cases.values():
        run()
    times: dict[str, list[float]] = {name: [] for name in cases}
    load_before = os.getloadavg()[0]
    for _ in range(repeats):
        for name, (run, items) in cases.items():
            start = time.perf_counter()
            run()
            times[name].append((time.perf_counter() - start) * 1e3 / items)
    return times, load_before, os.getloadavg()[0]
