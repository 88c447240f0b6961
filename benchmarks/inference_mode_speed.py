"""What torch's inference mode saves the tracker, whose step on the CPU is many small ops.

    python benchmarks/inference_mode_speed.py [--rounds 8]

``SalientTracker.init`` and ``step`` run in :func:`torch.inference_mode` (no version counters, no autograd
records). Prints, interleaved round by round (``--rounds``):

- the median microseconds of one small op (the particle filter's kind: a few arithmetic ops, a clamp, a slice,
  a sum, on ``(300, 4)`` boxes), at one torch thread, outside inference mode and inside it;
- the median ms a frame of whole runs of configs/target_aware.yaml (``run``, 120 frames of tlp_CarChase2 at
  640x360 and of David at 320x240, from the true first box, its one torch thread and its spare core), as it
  steps and with ``torch.inference_mode`` made a null context for the run (the tracker without it), and the
  median over the rounds of the one's time over the other's. The two give the same boxes (checked here).

Run it on a quiet machine.
"""

from __future__ import annotations

import contextlib
import platform
import statistics

import torch

from saltorch.config import load_config
from saltorch.data import open_clip
from saltorch.evaluation.experiment import TRACKING_CLIPS
from saltorch.tracking.tracker import SalientTracker
from interleaved import interleaved_times, parse_rounds  # benchmarks/interleaved.py, beside this script

CLIPS = ("tlp_CarChase2", "David")
FRAMES = 120
SMALL_OPS = 8  # a call of small_ops: mul, add, clamp, slice, sum, add, expand, contiguous
CALLS = 2000


def small_ops(boxes: torch.Tensor, other: torch.Tensor) -> torch.Tensor:
    out = boxes
    for _ in range(CALLS):
        out = (out * 0.5 + other).clamp(0, 1)[:, :2].sum(dim=1, keepdim=True) + boxes[:, :1]
        out = out.expand_as(boxes).contiguous()
    return out


@contextlib.contextmanager
def without_inference_mode():
    """The tracker as it was before it stepped in inference mode: ``torch.inference_mode`` a null context."""
    kept = torch.inference_mode
    torch.inference_mode = lambda mode=True: contextlib.nullcontext()
    try:
        yield
    finally:
        torch.inference_mode = kept


def main() -> None:
    rounds = parse_rounds(__doc__.splitlines()[0], TRACKING_CLIPS, CLIPS)
    if rounds is None:
        return
    torch.set_num_threads(1)
    print(f"{platform.processor() or platform.machine()}, torch {torch.__version__}, "
          f"{torch.backends.cpu.get_cpu_capability()}, {rounds} rounds")
    boxes, other = torch.rand(300, 4), torch.rand(300, 4)

    def ops_inside():
        with torch.inference_mode():
            small_ops(boxes, other)

    times, before, after = interleaved_times(
        {"outside": (lambda: small_ops(boxes, other), CALLS * SMALL_OPS), "inside": (ops_inside, CALLS * SMALL_OPS)},
        rounds * 4)
    print(f"one small op, us: outside inference mode {statistics.median(times['outside']) * 1e3:.2f}, "
          f"inside {statistics.median(times['inside']) * 1e3:.2f} (load {before:.2f} -> {after:.2f})")

    config = load_config("target_aware", ["threads=1", "tracker.init=groundtruth"])
    for name in CLIPS:
        clip = open_clip(str(TRACKING_CLIPS / name), max_side=640).slice(0, FRAMES)
        tracked = {}

        def as_it_steps():
            tracked["inside"] = SalientTracker(config).run(clip).boxes

        def without():
            with without_inference_mode():
                tracked["outside"] = SalientTracker(config).run(clip).boxes

        times, before, after = interleaved_times({"inside": (as_it_steps, len(clip)), "outside": (without, len(clip))},
                                                 rounds)
        if not torch.equal(tracked["inside"], tracked["outside"]):
            raise SystemExit(f"{name}: the two ways gave other boxes")
        ratio = statistics.median(b / a for a, b in zip(times["inside"], times["outside"]))
        height, width = clip.frame(0).shape[-2:]
        print(f"{name} ({width}x{height}), ms a frame: in inference mode {statistics.median(times['inside']):.2f}, "
              f"without {statistics.median(times['outside']):.2f}; without / with, rounds' median {ratio:.3f} "
              f"(load {before:.2f} -> {after:.2f}; the same boxes)")


if __name__ == "__main__":
    main()
