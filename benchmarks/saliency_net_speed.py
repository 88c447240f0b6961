"""Speed of a learned saliency network: a training step (as experiments/train_saliency_cnn.py takes it) and
inference on one frame at 320 px.

    python benchmarks/saliency_net_speed.py [--model saltorch.saliency.models:SaliencyUNet] [--side 160]
                                            [--batch-size 16] [--repeats 7] [--threads N]

Training step: a batch of ``--batch-size`` random images and masks at ``--side`` x ``--side``, augmented, the
hybrid loss on every side output, backward and an AdamW step. Inference: one 320 x 240 frame (no grad,
eval mode). Prints the medians over ``--repeats`` timings (after one warm-up), the machine and the settings.
Run it on a quiet machine.
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import sys
import time
from pathlib import Path

import torch

from saltorch.config import LearnedMapConfig
from saltorch.saliency.fusion import load_learned_map
from saltorch.saliency.models import hybrid_saliency_loss

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "experiments"))
from train_saliency_cnn import augment, side_logits  # noqa: E402  (the script's own augmentation)


def median_seconds(step, repeats: int) -> float:
    step()  # warm-up
    times = []
    for _ in range(repeats):
        started = time.perf_counter()
        step()
        times.append(time.perf_counter() - started)
    return statistics.median(times)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--model", default="saltorch.saliency.models:SaliencyUNet")
    parser.add_argument("--side", type=int, default=160)
    parser.add_argument("--batch-size", type=int, default=16)
    parser.add_argument("--repeats", type=int, default=7)
    parser.add_argument("--threads", type=int, default=None)
    args = parser.parse_args()
    if args.threads is not None:
        torch.set_num_threads(args.threads)
    torch.manual_seed(0)
    net = load_learned_map(LearnedMapConfig(module=args.model)).train()
    optimizer = torch.optim.AdamW(net.parameters(), lr=1e-3)
    generator = torch.Generator().manual_seed(0)
    images = torch.rand(args.batch_size, 3, args.side, args.side)
    masks = (torch.rand(args.batch_size, 1, args.side, args.side) > 0.5).float()

    def training_step() -> None:
        batch, target = augment(images, masks, generator)
        loss = hybrid_saliency_loss(side_logits(net, batch), target)
        optimizer.zero_grad(set_to_none=True)
        loss.backward()
        optimizer.step()

    step = median_seconds(training_step, args.repeats)
    net.eval()
    frame = torch.rand(1, 3, 240, 320)
    with torch.no_grad():
        inference = median_seconds(lambda: net(frame), args.repeats)
    parameters = sum(p.numel() for p in net.parameters())
    print(f"{args.model}: {parameters / 1e6:.2f} M parameters; {platform.machine()}, {os.cpu_count()} cores, "
          f"{torch.get_num_threads()} torch threads, torch {torch.__version__}; load "
          f"{os.getloadavg()[0]:.2f}")
    print(f"training step, batch {args.batch_size} at {args.side} px: {step * 1000:.0f} ms "
          f"({args.batch_size / step:.1f} images/s)")
    print(f"inference, one 320x240 frame: {inference * 1000:.1f} ms")


if __name__ == "__main__":
    main()
