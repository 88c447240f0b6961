"""Train saltorch.saliency.models.TinySaliencyNet on salient-object masks,
for the fusion's learned map (fusion.learned).

    python experiments/train_saliency_cnn.py --out DIR [--images DIR --masks DIR] [--minutes 3] [--steps N]
                                             [--side 128] [--batch-size 8] [--lr 0.003] [--holdout-fraction 0.2]
                                             [--seed 0]

The image / mask pairs (default ../shared/data/saliency/ECSSD) are split by ``--seed``: ``--holdout-fraction``
of them are kept aside for scoring, and a tenth of the rest for validation. The network trains on the others,
squashed to ``--side`` x ``--side`` (random crops, flips, contrast and brightness jitter), with
:func:`saltorch.saliency.models.saliency_loss`, for ``--steps`` steps or ``--minutes``, whichever ends first (Ctrl-C
ends it early and keeps what was learned). Written to ``--out``, each file atomically:

* ``checkpoint.pt``: the ``state_dict`` of the best validation max F, checked every 100 steps (saved when it
  improves, so an interrupted run keeps its best);
* ``train_log.csv``: ``step,loss,validation_max_f`` every 100 steps;
* ``metrics.json``: on the held-out images (maps at each image's size, max F with beta^2 = 0.3, as
  ``saltorch.saliency_eval``), the mean max F of the learned map, of the hand-made fused map (default config,
  long side 320) and of the fusion with the learned map joined through the config (``fusion.learned``,
  ``--learned-weight``): the round trip ``configs/learned_map.yaml`` describes.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

import cv2
import numpy as np
import torch
import torch.nn.functional as F
from tqdm import tqdm

from saltorch.config import load_config
from saltorch.errors import SaltorchError
from saltorch.evaluation.experiment import ECSSD, add_arguments, command
from saltorch.evaluation.metrics import max_f_measure
from saltorch.data.saliency import SaliencySet, read_pair
from saltorch.saliency.fusion import StaticSaliency, fuse_maps
from saltorch.saliency.models import TinySaliencyNet, saliency_loss

MODULE = "saltorch.saliency.models:TinySaliencyNet"


def write_text(path: Path, text: str) -> None:
    temporary = path.with_name(f".{path.name}.partial")
    temporary.write_text(text)
    os.replace(temporary, path)


def save_checkpoint(net: torch.nn.Module, path: Path) -> None:
    temporary = path.with_name(f".{path.name}.partial")
    torch.save(net.state_dict(), temporary)
    os.replace(temporary, path)


def load_set(pairs, side: int) -> tuple[torch.Tensor, torch.Tensor, list[tuple[np.ndarray, np.ndarray]]]:
    """Images ``(N, 3, side, side)`` and soft masks ``(N, 1, side, side)`` for training, and the originals."""
    images, masks, originals = [], [], []
    for pair in pairs:
        image, mask = read_pair(pair)
        mask = mask > 127
        originals.append((image, mask))
        images.append(cv2.resize(image, (side, side), interpolation=cv2.INTER_AREA))
        masks.append(cv2.resize(mask.astype(np.float32), (side, side), interpolation=cv2.INTER_AREA))
    frames = torch.from_numpy(np.stack(images)).permute(0, 3, 1, 2).float().div(255)
    return frames, torch.from_numpy(np.stack(masks))[:, None], originals


def augment(frames: torch.Tensor, masks: torch.Tensor, generator: torch.Generator) -> tuple[torch.Tensor, torch.Tensor]:
    """A random crop of 60-100 % of the side resized back, a horizontal flip, and a contrast / brightness
    jitter of each image; the masks follow the geometry."""
    side = frames.shape[-1]
    out_frames, out_masks = [], []
    for image, mask in zip(frames, masks):
        scale, x, y, flip, contrast, brightness = torch.rand(6, generator=generator).tolist()
        crop = max(8, round(side * (0.6 + 0.4 * scale)))
        x, y = round(x * (side - crop)), round(y * (side - crop))
        image, mask = image[None, :, y : y + crop, x : x + crop], mask[None, :, y : y + crop, x : x + crop]
        if flip < 0.5:
            image, mask = image.flip(-1), mask.flip(-1)
        image = F.interpolate(image, size=(side, side), mode="bilinear", align_corners=False)
        mask = F.interpolate(mask, size=(side, side), mode="bilinear", align_corners=False)
        mean = image.mean()
        image = ((image - mean) * (0.8 + 0.4 * contrast) + mean + 0.2 * (brightness - 0.5)).clamp(0, 1)
        out_frames.append(image)
        out_masks.append(mask)
    return torch.cat(out_frames), torch.cat(out_masks)


@torch.no_grad()
def validation_max_f(net: TinySaliencyNet, frames: torch.Tensor, masks: torch.Tensor) -> float:
    """Mean max F of the network's maps on ``frames`` against ``masks`` > 0.5, both at the training side."""
    net.eval()
    maps = net(frames)
    net.train()
    return float(np.mean([max_f_measure(m[0], k[0] > 0.5) for m, k in zip(maps, masks)]))


def train(
    net: TinySaliencyNet,
    frames: torch.Tensor,
    masks: torch.Tensor,
    steps: int,
    seconds: float,
    batch_size: int,
    lr: float,
    generator: torch.Generator,
    checkpoint: Path | None = None,
    log: Path | None = None,
    validation: tuple[torch.Tensor, torch.Tensor] | None = None,
    every: int = 100,
) -> int:
    """AdamW (weight decay 1e-4) on random augmented batches until ``steps`` or ``seconds``; returns the steps
    done. With ``validation`` (frames, masks) the weights of the best validation max F, checked every
    ``every`` steps and at the end, are kept (a tiny set overfits: on 80 ECSSD images the held-out max F
    falls after about a thousand steps); without, the last ones."""
    optimizer = torch.optim.AdamW(net.parameters(), lr=lr, weight_decay=1e-4)
    net.train()
    started, done, lines = time.perf_counter(), 0, ["step,loss,validation_max_f"]
    best, best_state = -1.0, None

    def checkpoint_now(loss: float) -> None:
        nonlocal best, best_state
        score = validation_max_f(net, *validation) if validation is not None else float("nan")
        lines.append(f"{done},{loss:.5f},{score:.4f}")
        if validation is None or score > best:
            best, best_state = score, {k: v.detach().clone() for k, v in net.state_dict().items()}
            if checkpoint is not None:
                save_checkpoint(net, checkpoint)
        if log is not None:
            write_text(log, "\n".join(lines) + "\n")

    bar = tqdm(total=steps, desc="training", unit="step", leave=False)
    loss = torch.tensor(float("nan"))
    try:
        while done < steps and time.perf_counter() - started < seconds:
            pick = torch.randint(0, len(frames), (min(batch_size, len(frames)),), generator=generator)
            batch, target = augment(frames[pick], masks[pick], generator)
            optimizer.zero_grad()
            loss = saliency_loss(net.logits(batch), target)
            loss.backward()
            optimizer.step()
            done += 1
            bar.update()
            if done % 10 == 0:
                bar.set_postfix(loss=f"{loss.item():.3f}", best=f"{best:.3f}")
            if done % every == 0:
                checkpoint_now(loss.item())
    except KeyboardInterrupt:
        print(f"saltorch: interrupted after {done} steps; keeping what was learned", file=sys.stderr)
    finally:
        bar.close()
    if done % every != 0:
        checkpoint_now(loss.item())
    net.load_state_dict(best_state)
    net.eval()
    return done


def _to_frame(image: np.ndarray, max_side: int | None) -> torch.Tensor:
    height, width = image.shape[:2]
    if max_side is not None and max(height, width) > max_side:
        scale = max_side / max(height, width)
        image = cv2.resize(image, (round(width * scale), round(height * scale)), interpolation=cv2.INTER_AREA)
    return torch.from_numpy(image).permute(2, 0, 1).float().div(255)[None]


def _full_size(value: torch.Tensor, size: tuple[int, int]) -> torch.Tensor:
    return F.interpolate(value.float(), size=size, mode="bilinear", align_corners=False)[0, 0].clamp(0, 1)


@torch.no_grad()
def score(net: TinySaliencyNet, originals, side: int, checkpoint: Path, learned_weight: float) -> dict[str, float]:
    """Mean max F on ``originals`` of the learned map, the hand-made fused map and the fusion with the learned
    map loaded back from ``checkpoint`` through the config."""
    config = load_config(None, [f"fusion.learned.module={MODULE}", f"fusion.learned.checkpoint={checkpoint}",
                                f"fusion.learned.weight={learned_weight}"])
    joined = StaticSaliency.from_config(config)  # the round trip: import path + checkpoint -> one more map
    static_count = len(config.fusion.features)
    results: dict[str, list[float]] = {"learned": [], "fused": [], "fused_with_learned": []}
    for image, mask in tqdm(originals, desc="scoring", unit="image", leave=False):
        size = mask.shape
        small = torch.from_numpy(cv2.resize(image, (side, side), interpolation=cv2.INTER_AREA))
        learned = net(small.permute(2, 0, 1).float().div(255)[None])
        results["learned"].append(max_f_measure(_full_size(learned, size), torch.from_numpy(mask)))
        maps = joined.feature_maps(_to_frame(image, 320))  # the learned map here runs at 320, unsquashed
        fused = fuse_maps(maps[:, :static_count], joined.weights[:static_count])
        results["fused"].append(max_f_measure(_full_size(fused, size), torch.from_numpy(mask)))
        both = fuse_maps(maps, joined.weights)
        results["fused_with_learned"].append(max_f_measure(_full_size(both, size), torch.from_numpy(mask)))
    return {f"max_f_{name}": float(np.mean(values)) for name, values in results.items()}


@command("the checkpoint saved last is kept in --out")
def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=" ".join(__doc__.split("\n\n")[0].split()))
    parser.add_argument("--images", type=Path, default=ECSSD / "images")
    parser.add_argument("--masks", type=Path, default=ECSSD / "masks")
    add_arguments(parser, out=True)
    parser.add_argument("--side", type=int, default=128)
    parser.add_argument("--minutes", type=float, default=3.0)
    parser.add_argument("--steps", type=int, default=100_000)
    parser.add_argument("--batch-size", type=int, default=8)
    parser.add_argument("--lr", type=float, default=3e-3)
    parser.add_argument("--holdout-fraction", type=float, default=0.2)
    parser.add_argument("--learned-weight", type=float, default=0.25)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    if not 0.0 < args.holdout_fraction < 1.0:
        raise SaltorchError(f"--holdout-fraction: got {args.holdout_fraction}, allowed: a number in (0, 1)")
    if args.side < 16 or args.steps < 1 or args.minutes <= 0 or args.batch_size < 1 or args.lr <= 0:
        raise SaltorchError("--side >= 16, --steps >= 1, --batch-size >= 1, --minutes > 0 and --lr > 0 expected")
    for folder, option in ((args.images, "--images"), (args.masks, "--masks")):
        if not folder.is_dir():
            raise SaltorchError(f"{option} {folder}: not a folder")
    pairs = list(SaliencySet(args.images, args.masks))
    if len(pairs) < 2:
        raise SaltorchError(f"--images {args.images}: {len(pairs)} image, need at least 2 (train and held out)")
    generator = torch.Generator().manual_seed(args.seed)
    order = torch.randperm(len(pairs), generator=generator).tolist()
    held_count = min(max(1, round(args.holdout_fraction * len(pairs))), len(pairs) - 1)
    held = [pairs[i] for i in sorted(order[:held_count])]
    training = [pairs[i] for i in sorted(order[held_count:])]
    # a tenth of the training images chooses the checkpoint; the held-out ones only score the result
    validation_count = max(1, round(0.1 * len(training))) if len(training) >= 4 else 0
    validation_set = training[:validation_count]
    frames, masks, _ = load_set(training[validation_count:], args.side)
    validation = load_set(validation_set, args.side)[:2] if validation_set else None
    _, _, originals = load_set(held, args.side)
    args.out.mkdir(parents=True, exist_ok=True)
    torch.manual_seed(args.seed)  # the network's initial weights
    net = TinySaliencyNet()
    checkpoint = args.out / "checkpoint.pt"
    started = time.perf_counter()
    done = train(net, frames, masks, args.steps, 60 * args.minutes, args.batch_size, args.lr, generator,
                 checkpoint, args.out / "train_log.csv", validation)
    seconds = time.perf_counter() - started
    metrics = score(net, originals, args.side, checkpoint, args.learned_weight)
    metrics.update(
        steps=done,
        seed=args.seed,
        train_seconds=round(seconds, 1),
        images_train=len(training) - validation_count,
        images_validation=validation_count,
        images_heldout=len(held),
        side=args.side,
        learned_weight=args.learned_weight,
        checkpoint=str(checkpoint),
        heldout=[pair.name for pair in held],
    )
    write_text(args.out / "metrics.json", json.dumps(metrics, indent=2) + "\n")
    print(
        f"{done} steps in {seconds:.0f} s; max F on {len(held)} held-out images: learned "
        f"{metrics['max_f_learned']:.3f}, hand-made fused {metrics['max_f_fused']:.3f}, fused with the learned map "
        f"{metrics['max_f_fused_with_learned']:.3f}\n"
        f"use it: fusion.learned.module={MODULE} fusion.learned.checkpoint={checkpoint}"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
