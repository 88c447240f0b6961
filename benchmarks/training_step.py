"""Cost of fitting the tracker by gradient: one training step over a clip, and the per-frame step eager vs compiled.

    python benchmarks/training_step.py [--frames 100] [--particles 100] [--repeats 3] [--threads N]
                                       [--no-compile-training] [--config configs/target_aware.yaml]

On a synthetic 320x240 clip (``moving_object``; its static feature maps computed once, not timed):

* training step: :class:`saltorch.tracking.learning.LearnableTracker` forward over the clip plus the backward of
  :func:`~saltorch.tracking.learning.tracking_loss`, with the frame tables (edges, colour integral histograms) built
  inside the step; built once beforehand; and, as ``experiments/learn_weights.py`` does, built once with the
  map tables too (:meth:`~saltorch.tracking.learning.LearnableTracker.map_tables`: eq. 12 with no integral image in
  the step);
* the per-frame filter step (:meth:`LearnableTracker.filter_step`, no grad) eager and through ``torch.compile``
  (median of torch.utils.benchmark's blocked_autorange), with the compile time and the largest box difference
  between the two tracks;
* the training step with the compiled per-frame step (forward and backward compiled), unless
  ``--no-compile-training`` (its compile takes minutes on two cores).

With ``--config`` the twin is that config's (with ``fusion.weighting: fixed``, ``fusion.selection: static``);
one with target-aware terms is timed for its training steps only (its per-frame loop is eager).

Prints medians in seconds / milliseconds, the machine and the settings. Run it on a quiet machine.
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import time

import torch
from torch.utils.benchmark import Timer

from saltorch.config import load_config
from saltorch.data import SyntheticClip
from saltorch.saliency.fusion import StaticSaliency
from saltorch.tracking.learning import LearnableTracker, draw_noise, tracking_loss


def training_step(tracker, maps, frames, truth, draws, tables=None, map_tables=None) -> float:
    started = time.perf_counter()
    tracker.zero_grad()
    boxes = tracker(maps, frames, truth[0], draws=draws, tables=tables, map_tables=map_tables)
    tracking_loss(boxes, truth).backward()
    return time.perf_counter() - started


def median_seconds(repeats: int, *args, **kwargs) -> float:
    return statistics.median(training_step(*args, **kwargs) for _ in range(repeats))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=100)
    parser.add_argument("--particles", type=int, default=100)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--threads", type=int, default=torch.get_num_threads())
    parser.add_argument("--no-compile-training", action="store_true")
    parser.add_argument("--config", default=None, help="a config YAML (default: the paper's)")
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    print(f"# {platform.processor() or platform.machine()}, {os.cpu_count()} cores, {args.threads} torch threads, "
          f"torch {torch.__version__}, CPU")
    print(f"# clip: synthetic moving_object, {args.frames} frames 320x240, {args.particles} particles, alpha 0.5, "
          f"config {args.config or 'the paper (defaults)'}; median of", args.repeats)
    clip = SyntheticClip("moving_object", seed=0, frames=args.frames)
    frames, truth = clip.batch(), clip.groundtruth.double()
    config = load_config(args.config, [f"tracker.particles={args.particles}", "fusion.weighting=fixed",
                                       "fusion.selection=static"])
    with torch.no_grad():
        maps = torch.cat([StaticSaliency.from_config(config).feature_maps(chunk) for chunk in frames.split(16)])
    tracker = LearnableTracker.from_config(config, alpha=0.5)
    draws = draw_noise(args.frames, args.particles, torch.Generator().manual_seed(0))
    training_step(tracker, maps, frames, truth, draws)  # warm-up
    full = median_seconds(args.repeats, tracker, maps, frames, truth, draws)
    tables = tracker.frame_tables(frames)
    cached = median_seconds(args.repeats, tracker, maps, frames, truth, draws, tables)
    map_tables = tracker.map_tables(maps)
    tabled = median_seconds(args.repeats, tracker, maps, frames, truth, draws, tables, map_tables)
    print("\n| what | median |\n|---|---|")
    print(f"| training step, {args.frames} frames (forward + backward, frame tables built in it) | {full:.2f} s |")
    print(f"| training step, {args.frames} frames (frame tables built once) | {cached:.2f} s "
          f"({cached / (args.frames - 1) * 1000:.1f} ms per frame) |")
    print(f"| training step, {args.frames} frames (frame tables and map tables built once, as learn_weights "
          f"caches them) | {tabled:.2f} s ({tabled / (args.frames - 1) * 1000:.1f} ms per frame) |")
    if tracker.target_aware:
        return

    with torch.no_grad():
        inputs = tracker.prepare(maps, frames, tables)
        state = tracker.initial_state(inputs, truth[0], draws.walk[0])
        frame = (inputs.object_integral[1:2], inputs.edge_integral[1:2], inputs.histogram_integral[1:2],
                 draws.walk[1], draws.offsets[1])
        eager_ms = Timer("step(state, *frame)", globals=dict(step=tracker.filter_step, state=state, frame=frame)
                         ).blocked_autorange(min_run_time=2.0).median * 1000
        eager_boxes = tracker(maps, frames, truth[0], draws=draws, tables=tables)
        started = time.perf_counter()
        compiled_step = tracker.compile_step(fullgraph=True)  # forward (and training) use it from here
        compiled_step(state, *frame)
        compile_seconds = time.perf_counter() - started
        compiled_ms = Timer("step(state, *frame)", globals=dict(step=compiled_step, state=state, frame=frame)
                            ).blocked_autorange(min_run_time=2.0).median * 1000
        compiled_boxes = tracker(maps, frames, truth[0], draws=draws, tables=tables)
    difference = (compiled_boxes - eager_boxes).abs().max().item()
    print(f"| per-frame step, eager (no grad) | {eager_ms:.2f} ms |")
    print(f"| per-frame step, torch.compile (no grad; compiled in {compile_seconds:.0f} s) | {compiled_ms:.2f} ms "
          f"({eager_ms / compiled_ms:.1f}x) |")
    print(f"| largest box difference, compiled vs eager track over {args.frames} frames | {difference:.2e} px |")
    if not args.no_compile_training:
        started = time.perf_counter()
        training_step(tracker, maps, frames, truth, draws, tables)  # compiles the forward and the backward
        compile_seconds = time.perf_counter() - started
        compiled = median_seconds(args.repeats, tracker, maps, frames, truth, draws, tables)
        print(f"| training step with the compiled per-frame step (frame tables built once; first step with "
              f"compiling {compile_seconds:.0f} s) | {compiled:.2f} s ({cached / compiled:.1f}x) |")


if __name__ == "__main__":
    main()
