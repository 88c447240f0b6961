"""How far a tracker's box moves where nothing in the scene does: each clip's first frame held still, or moved
by whole pixels a frame.

    python experiments/still_frames.py [--clips ../shared/data/tracking] [--config target_aware] \
        [--names David,Crossing] [--frames 30] [--step 0,0] [--particles 300,1000,3000] [--out FILE] [key=value ...]

For each clip, a clip of its own: its first frame ``--frames`` times, moved by ``--step`` whole pixels (x, y) a
frame (``np.roll``: the scene wraps round at the border, so nothing else changes), its truth the first true box
moved the same. The tracker (``--config`` with the ``key=value`` overrides and ``tracker.init=groundtruth``,
the frames at the config's ``data.max_side``) starts on the first true box; for each count of ``--particles``
(``tracker.particles``) the table gives the RMS over the frames after the first of the box centre's distance
from the truth, original pixels. On a still frame an exact estimate does not move at all: what a particle
filter's moves by is its Monte Carlo error, which falls as the square root of the particles, plus what its
models learn on a box that is off. With a step the mean offset shows a lag (against the step) or a lead.
The last row is the median over clips. Exit 0; 2 for bad input (one line naming it); 130 interrupted (nothing
is written before the table is whole).
"""

from __future__ import annotations

import argparse
import statistics
import sys
from pathlib import Path

import numpy as np
import torch

from saltorch.config import load_config
from saltorch.data import open_clip
from saltorch.data.base import Clip
from saltorch.errors import SaltorchError
from saltorch.evaluation.experiment import TRACKING_CLIPS, at_least, clip_names, command, print_table
from saltorch.tracking.registry import build_tracker, run_tracker


class MovedFrame(Clip):
    """``frame`` ``(H, W, 3)`` uint8 ``frames`` times, frame ``t`` rolled by ``t * step`` whole pixels (x, y),
    with ``box`` ``(x, y, w, h)`` (0-based native pixels) moved the same as its truth."""

    def __init__(self, frame: np.ndarray, box: np.ndarray, step: tuple[int, int], frames: int,
                 max_side: int | None = None, name: str = "moved") -> None:
        super().__init__(max_side)
        self.name, self._frame, self._step, self._count = name, frame, step, frames
        self.native_size = frame.shape[:2]
        moves = np.arange(frames, dtype=np.float64)[:, None] * np.array([step[0], step[1], 0.0, 0.0])
        self._native_groundtruth = np.asarray(box, dtype=np.float64)[None] + moves

    def __len__(self) -> int:
        return self._count

    def _read(self, start: int, stop: int):
        for index in range(start, stop):
            shift = (index * self._step[1], index * self._step[0])
            yield np.ascontiguousarray(np.roll(self._frame, shift, axis=(0, 1)))


def centre_offsets(track: np.ndarray, truth: np.ndarray) -> np.ndarray:
    """``(T, 2)`` each box centre minus the true one (x, y)."""
    return (track[:, :2] + track[:, 2:] / 2) - (truth[:, :2] + truth[:, 2:] / 2)


def rms(offsets: np.ndarray) -> float:
    """The root mean square of the offsets' lengths over the frames after the first (the start box is given)."""
    return float(np.sqrt((offsets[1:] ** 2).sum(axis=1).mean()))


def still_table(clips: Path, names: list[str], config: str, overrides: list[str], frames: int,
                step: tuple[int, int], particles: list[int]) -> str:
    """The markdown table: a row per clip, the RMS offset for each count of particles, and the mean offset
    (x, y) at the first count."""
    configs = [load_config(config, ["tracker.init=groundtruth", *overrides, f"tracker.particles={count}"])
               for count in particles]
    header = ["clip", *[f"RMS offset, {count} particles (px)" for count in particles],
              f"mean offset x, y, {particles[0]} particles (px)"]
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    columns: list[list[float]] = [[] for _ in particles]
    for name in names:
        source = open_clip(clips / name, max_side=configs[0].data.max_side)
        if source.groundtruth is None or not torch.isfinite(source.groundtruth[0]).all():
            raise SaltorchError(f"{clips / name}: no true box on its first frame to start from")
        frame = next(iter(source._read(0, 1)))
        clip = MovedFrame(frame, source._native_groundtruth[0], step, frames, configs[0].data.max_side, name)
        truth = clip.native_groundtruth.numpy().astype(np.float64)
        cells, first_mean = [], None
        for index, settings in enumerate(configs):
            result = run_tracker(build_tracker("saltorch", settings), clip, clip.groundtruth[0])
            offsets = centre_offsets(clip.to_native(result.boxes).numpy().astype(np.float64), truth)
            columns[index].append(rms(offsets))
            cells.append(f"{columns[index][-1]:.2f}")
            if first_mean is None:
                first_mean = offsets[1:].mean(axis=0)
        lines.append(f"| {name} | " + " | ".join(cells) + f" | {first_mean[0]:+.2f}, {first_mean[1]:+.2f} |")
        print(f"{name}: done", file=sys.stderr, flush=True)
    medians = " | ".join(f"**{statistics.median(column):.2f}**" for column in columns)
    lines.append(f"| **median** | {medians} | |")
    return "\n".join(lines) + "\n"


def _step(text: str) -> tuple[int, int]:
    try:
        x, y = (int(part) for part in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected two whole pixels x,y, got {text!r}") from None
    return x, y


def _counts(text: str) -> list[int]:
    try:
        counts = [int(part) for part in text.split(",")]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected comma-separated particle counts, got {text!r}") from None
    if not counts or min(counts) < 1:
        raise argparse.ArgumentTypeError(f"expected counts of at least 1, got {text!r}")
    return counts


@command("nothing was written")
def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0],
                                     formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    parser.add_argument("--clips", type=Path, default=TRACKING_CLIPS, help="the clips' folder (OTB layout)")
    parser.add_argument("--config", default="target_aware", help="a config name or YAML path")
    parser.add_argument("--names", help="comma-separated clip names (default: every clip with a groundtruth_rect.txt)")
    parser.add_argument("--frames", type=int, default=30, help="frames of each clip made (>= 2)")
    parser.add_argument("--step", type=_step, default=(0, 0), help="whole pixels x,y the frame moves a frame")
    parser.add_argument("--particles", type=_counts, default=[300], help="comma-separated tracker.particles")
    parser.add_argument("--out", type=Path, help="also write the table here (markdown)")
    parser.add_argument("overrides", nargs="*", help="key.sub=value config overrides")
    args = parser.parse_args(argv)
    at_least(args.frames, 2, "--frames")
    names = clip_names(args.clips, args.names)
    table = still_table(args.clips, names, args.config, args.overrides, args.frames, args.step, args.particles)
    return print_table(table, args.out)


if __name__ == "__main__":
    sys.exit(main())
