"""Train a saliency network from scratch on salient-object masks (DUTS-TR), for the fusion's learned map.

    python experiments/train_saliency_cnn.py --out DIR [--data DIR] [--model saltorch.saliency.models:SaliencyUNet]
        [--side 160] [--epochs 20] [--minutes 120] [--batch-size 16] [--lr 0.002] [--validation-fraction 0.05]
        [--test DIR] [--device cpu|cuda] [--threads N] [--seed 0] [--restart]

``--data`` is a saliency set's root in the field's layouts (DUTS ``DUTS-TR-Image/`` + ``DUTS-TR-Mask/``,
``images/`` + ``masks/``: :mod:`saltorch.data.saliency`; default the DUTS-TR sample of ../shared/data). Its
pairs are split by ``--seed``: ``--validation-fraction`` of them choose the checkpoint (the data set's max F,
the field's definition, :mod:`saltorch.evaluation.saliency_metrics`), the rest train. The test set
(``--test``, default ECSSD) is never trained or chosen on: it is scored once, at the end.

Training: images and soft masks squashed to ``--side`` x ``--side``; each batch augmented (a random crop of
70-100 % of the side at a random place, a horizontal flip, brightness, contrast and saturation jitter); AdamW
with a one-cycle learning rate over ``--epochs``; BASNet's hybrid loss on every deep-supervision output
(:func:`saltorch.saliency.models.hybrid_saliency_loss`). It stops after ``--epochs`` or ``--minutes``,
whichever comes first, with a progress bar that shows the loss and the last validation max F.

Written to ``--out``, each file atomically: ``last.pt`` (everything to resume: weights, optimiser, schedule,
the epoch and the batch reached; a step's random draws depend on the seed and the step only), after every
epoch and when interrupted (Ctrl-C or SIGTERM): the same command then goes on where it stopped
(``--restart`` starts again); ``best.pt`` (the ``state_dict`` of the best validation max F: the checkpoint
``fusion.learned.checkpoint`` takes); ``train_log.csv`` (per epoch: loss, validation max F and S-measure,
minutes); at the end ``record.json``: the data, the split, epochs, steps, minutes, the validation history
and the test set's table (the learned map, the hand-made fused map, the fusion with the learned map joined
through the config, the CRF), as ``python -m saltorch.saliency_eval`` scores them.
"""

from __future__ import annotations

import argparse
import csv
import io
import json
import math
import os
import platform
import sys
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import cv2
import torch
import torch.nn.functional as F
from tqdm import tqdm

from saltorch.config import LearnedMapConfig, load_config
from saltorch.data.saliency import SaliencySet, read_pair
from saltorch.errors import SaltorchError
from saltorch.evaluation.experiment import ECSSD, SHARED_DATA, add_arguments, command, set_threads
from saltorch.evaluation.saliency import evaluate_folder
from saltorch.evaluation.saliency_metrics import SaliencyScores
from saltorch.outputs import write_text
from saltorch.saliency.fusion import load_learned_map
from saltorch.saliency.models import hybrid_saliency_loss

DUTS_SAMPLE = SHARED_DATA / "saliency" / "DUTS-TR"
RESUMED_KEYS = ("data", "model", "side", "epochs", "batch_size", "lr", "validation_fraction", "seed")


@dataclass
class Settings:
    """What a run is made of: a resumed run must be given the same."""

    data: str
    model: str
    side: int
    epochs: int
    batch_size: int
    lr: float
    validation_fraction: float
    seed: int


def side_logits(net: torch.nn.Module, frames: torch.Tensor) -> list[torch.Tensor]:
    """Every deep-supervision output of ``net``, or its one map (a net without ``side_logits``)."""
    return net.side_logits(frames) if hasattr(net, "side_logits") else [net.logits(frames)]


def save_atomic(value, path: Path) -> None:
    temporary = path.with_name(f".{path.name}.partial")
    torch.save(value, temporary)
    os.replace(temporary, path)


def split(dataset: SaliencySet, fraction: float, seed: int) -> tuple[list[int], list[int]]:
    """Training and validation indices of ``dataset``, by ``seed``; validation gets ``fraction`` (at least 1)."""
    order = torch.randperm(len(dataset), generator=torch.Generator().manual_seed(seed)).tolist()
    count = min(max(1, round(fraction * len(dataset))), len(dataset) - 1)
    return sorted(order[count:]), sorted(order[:count])


def load_squashed(dataset: SaliencySet, indices: list[int], side: int, desc: str,
                  quiet: bool = False) -> tuple[torch.Tensor, torch.Tensor]:
    """Images ``(N, 3, side, side)`` and soft masks ``(N, 1, side, side)``, uint8, squashed to the side."""
    images = torch.empty(len(indices), 3, side, side, dtype=torch.uint8)
    masks = torch.empty(len(indices), 1, side, side, dtype=torch.uint8)
    for row, index in enumerate(tqdm(indices, desc=desc, unit="image", leave=False, disable=quiet)):
        image, mask = read_pair(dataset[index])
        images[row] = torch.from_numpy(cv2.resize(image, (side, side), interpolation=cv2.INTER_AREA)).permute(2, 0, 1)
        masks[row, 0] = torch.from_numpy(cv2.resize(mask, (side, side), interpolation=cv2.INTER_AREA))
    return images, masks


def augment(images: torch.Tensor, masks: torch.Tensor, generator: torch.Generator) -> tuple[torch.Tensor, torch.Tensor]:
    """A batch ``(B, 3, S, S)`` / ``(B, 1, S, S)`` in [0, 1] augmented as one warp: each sample cropped to 70-100 %
    of the side at a random place and resized back, flipped left-right with probability 1/2; then its
    brightness, contrast and saturation jittered by up to 20 %. The masks follow the geometry only."""
    batch = images.shape[0]
    draws = torch.rand(batch, 7, generator=generator).to(images.device)
    scale = 0.7 + 0.3 * draws[:, 0]
    shift_x, shift_y = (2 * draws[:, 1] - 1) * (1 - scale), (2 * draws[:, 2] - 1) * (1 - scale)
    flip = torch.where(draws[:, 3] < 0.5, -1.0, 1.0)
    theta = torch.zeros(batch, 2, 3, device=images.device, dtype=images.dtype)
    theta[:, 0, 0], theta[:, 0, 2] = scale * flip, shift_x
    theta[:, 1, 1], theta[:, 1, 2] = scale, shift_y
    grid = F.affine_grid(theta, list(images.shape), align_corners=False)
    images = F.grid_sample(images, grid, mode="bilinear", padding_mode="border", align_corners=False)
    masks = F.grid_sample(masks, grid, mode="bilinear", padding_mode="border", align_corners=False)
    brightness, contrast, saturation = (0.8 + 0.4 * draws[:, k].view(-1, 1, 1, 1) for k in (4, 5, 6))
    grey = images.mean(dim=1, keepdim=True)
    images = grey + (images - grey) * saturation
    mean = images.mean(dim=(1, 2, 3), keepdim=True)
    images = ((images - mean) * contrast + mean) * brightness
    return images.clamp(0, 1), masks


@torch.no_grad()
def validate(net: torch.nn.Module, images: torch.Tensor, masks: torch.Tensor, device: str,
             batch_size: int = 32) -> dict[str, float]:
    """The data set's figures (max F, S-measure ...) of the network's maps on the validation pairs, at the side
    they are stored at."""
    net.eval()
    scores = SaliencyScores()
    for start in range(0, len(images), batch_size):
        frames = images[start:start + batch_size].to(device).float().div(255)
        maps = net(frames).cpu()
        for value, mask in zip(maps, masks[start:start + batch_size]):
            scores.add(value[0].clamp(0, 1).numpy(), mask[0].numpy())
    net.train()
    return scores.results()


def _read_log(path: Path) -> list[dict]:
    if not path.exists():
        return []
    with open(path) as handle:
        return list(csv.DictReader(handle))


def _write_log(path: Path, rows: list[dict]) -> None:
    out = io.StringIO()
    writer = csv.DictWriter(out, fieldnames=["epoch", "steps", "loss", "validation_max_f", "validation_s_measure",
                                             "minutes"])
    writer.writeheader()
    writer.writerows(rows)
    write_text(path, out.getvalue())


def train(args: argparse.Namespace, settings: Settings) -> dict:
    """The training loop (resumable); returns the state at the end."""
    out: Path = args.out
    dataset = SaliencySet(settings.data)
    train_indices, validation_indices = split(dataset, settings.validation_fraction, settings.seed)
    images, masks = load_squashed(dataset, train_indices, settings.side, "loading training images", args.quiet)
    validation_images, validation_masks = load_squashed(dataset, validation_indices, settings.side,
                                                        "loading validation", args.quiet)
    device = args.device
    torch.manual_seed(settings.seed)  # the network's initial weights
    net = load_learned_map(LearnedMapConfig(module=settings.model)).train().to(device)
    optimizer = torch.optim.AdamW(net.parameters(), lr=settings.lr, weight_decay=1e-4)
    per_epoch = math.ceil(len(train_indices) / settings.batch_size)
    schedule = torch.optim.lr_scheduler.OneCycleLR(optimizer, max_lr=settings.lr, total_steps=settings.epochs * per_epoch,
                                                   pct_start=0.1)
    state = {"epoch": 0, "batch": 0, "steps": 0, "seconds": 0.0, "best": -1.0, "loss_sum": 0.0, "loss_count": 0}
    last = out / "last.pt"
    log_path = out / "train_log.csv"
    if last.exists() and not args.restart:
        saved = torch.load(last, map_location="cpu", weights_only=False)
        if saved["settings"] != asdict(settings):
            changed = [k for k in RESUMED_KEYS if saved["settings"].get(k) != asdict(settings)[k]]
            raise SaltorchError(f"{last}: made with other settings ({', '.join(changed)}); give the same, "
                                "another --out, or --restart")
        net.load_state_dict(saved["model"])
        optimizer.load_state_dict(saved["optimizer"])
        schedule.load_state_dict(saved["schedule"])
        state = saved["state"]
        print(f"saltorch: resuming {out} at epoch {state['epoch'] + 1}, batch {state['batch']} "
              f"({state['steps']} steps, {state['seconds'] / 60:.1f} min done)", file=sys.stderr)
    log = _read_log(log_path) if last.exists() and not args.restart else []

    def checkpoint() -> None:
        save_atomic({"settings": asdict(settings), "model": net.state_dict(), "optimizer": optimizer.state_dict(),
                     "schedule": schedule.state_dict(), "state": state}, last)

    budget = 60 * args.minutes
    started = time.perf_counter() - state["seconds"]
    total = settings.epochs * per_epoch
    bar = tqdm(total=total, initial=state["steps"], desc="training", unit="step", leave=False, disable=args.quiet)
    last_score = math.nan if not log else float(log[-1]["validation_max_f"])
    before, stepped = None, True
    try:
        while state["epoch"] < settings.epochs and time.perf_counter() - started < budget:
            # the epoch's order depends on the seed and the epoch only, so a resumed epoch goes on with it
            order = torch.randperm(len(train_indices), generator=torch.Generator().manual_seed(
                settings.seed * 1000 + state["epoch"]))
            while state["batch"] < per_epoch and time.perf_counter() - started < budget:
                pick = order[state["batch"] * settings.batch_size:(state["batch"] + 1) * settings.batch_size]
                # an interruption inside the step gives these back: the forward pass moves the batch norms'
                # running statistics (the weights and the optimiser change only in optimizer.step)
                before = [buffer.clone() for buffer in net.buffers()]
                stepped = False
                # each step's draws depend on the seed and the step only: a resumed run makes the same ones
                draws = torch.Generator().manual_seed(settings.seed * 1_000_003 + state["steps"])
                batch, target = augment(images[pick].to(device).float().div(255),
                                        masks[pick].to(device).float().div(255), draws)
                loss = hybrid_saliency_loss(side_logits(net, batch), target)
                optimizer.zero_grad(set_to_none=True)
                loss.backward()
                optimizer.step()
                schedule.step()
                stepped = True
                state["batch"] += 1
                state["steps"] += 1
                state["loss_sum"] += loss.item()
                state["loss_count"] += 1
                bar.update()
                if state["steps"] % 10 == 0:
                    bar.set_postfix(loss=f"{state['loss_sum'] / state['loss_count']:.3f}", val_max_f=f"{last_score:.3f}")
            state["seconds"] = time.perf_counter() - started
            if state["batch"] < per_epoch:
                break  # out of time mid-epoch: last.pt keeps the place
            scores = validate(net, validation_images, validation_masks, device)
            last_score = scores["max_f"]
            log.append({"epoch": state["epoch"] + 1, "steps": state["steps"],
                        "loss": f"{state['loss_sum'] / max(state['loss_count'], 1):.4f}",
                        "validation_max_f": f"{scores['max_f']:.4f}",
                        "validation_s_measure": f"{scores['s_measure']:.4f}",
                        "minutes": f"{state['seconds'] / 60:.2f}"})
            if scores["max_f"] > state["best"]:
                state["best"] = scores["max_f"]
                save_atomic(net.state_dict(), out / "best.pt")
            state.update(epoch=state["epoch"] + 1, batch=0, loss_sum=0.0, loss_count=0)
            checkpoint()
            _write_log(log_path, log)
    except KeyboardInterrupt:
        if before is not None and not stepped:
            with torch.no_grad():
                for buffer, kept in zip(net.buffers(), before):
                    buffer.copy_(kept)
        state["seconds"] = time.perf_counter() - started
        checkpoint()
        _write_log(log_path, log)
        raise
    finally:
        bar.close()
    state["seconds"] = time.perf_counter() - started
    checkpoint()
    if not (out / "best.pt").exists():  # stopped before the first epoch ended: the weights as they are
        save_atomic(net.state_dict(), out / "best.pt")
    return {"state": state, "log": log, "train": len(train_indices), "validation": len(validation_indices),
            "device": device, "per_epoch": per_epoch}


def score_test_set(args: argparse.Namespace, settings: Settings, checkpoint: Path) -> dict:
    """The test set's table: the hand-made maps with the learned map joined through the config, as
    ``python -m saltorch.saliency_eval`` scores them (its rows: every map, the learned one, fused, crf)."""
    overrides = [f"fusion.learned.module={settings.model}", f"fusion.learned.checkpoint={checkpoint}",
                 f"fusion.learned.weight={args.learned_weight}"]
    tables = {}
    for name, extra in (("hand_made", []), ("with_learned", overrides)):
        table, millis = evaluate_folder(args.test, None, args.out / "test" / name, load_config(None, extra),
                                        limit=args.test_limit, show_progress=not args.quiet)
        tables[name] = {row["map"]: {k: v for k, v in row.items() if k != "map"} for row in table}
        tables[name]["millis"] = millis
    return tables


@command("last.pt in --out keeps the run: the same command resumes it")
def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", type=Path, default=DUTS_SAMPLE, help="a saliency set's root (DUTS-TR ...)")
    parser.add_argument("--model", default="saltorch.saliency.models:SaliencyUNet", help="package.module:Class")
    add_arguments(parser, out=True, threads="torch threads (default: all cores)")
    parser.add_argument("--side", type=int, default=160)
    parser.add_argument("--epochs", type=int, default=20)
    parser.add_argument("--minutes", type=float, default=120.0)
    parser.add_argument("--batch-size", type=int, default=16)
    parser.add_argument("--lr", type=float, default=2e-3)
    parser.add_argument("--validation-fraction", type=float, default=0.05)
    parser.add_argument("--test", type=Path, default=ECSSD, help="scored once at the end (never trained or chosen on)")
    parser.add_argument("--test-limit", type=int, default=None, help="score only the test set's first N images")
    parser.add_argument("--learned-weight", type=float, default=0.25, help="its weight when joined to the fusion")
    parser.add_argument("--device", default="cpu", choices=["cpu", "cuda"])
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--restart", action="store_true", help="start again even where last.pt could resume")
    args = add_arguments(parser, quiet="no progress bars").parse_args(argv)
    if not 0.0 < args.validation_fraction < 1.0:
        raise SaltorchError(f"--validation-fraction: got {args.validation_fraction}, allowed: a number in (0, 1)")
    for value, option, low in ((args.side, "--side", 32), (args.epochs, "--epochs", 1), (args.batch_size, "--batch-size", 1)):
        if value < low:
            raise SaltorchError(f"{option}: got {value}, allowed: an integer >= {low}")
    if args.minutes <= 0 or args.lr <= 0:
        raise SaltorchError(f"--minutes and --lr: got {args.minutes} and {args.lr}, allowed: numbers > 0")
    if args.device == "cuda" and not torch.cuda.is_available():
        raise SaltorchError("--device cuda: no CUDA device here")
    for folder, option in ((args.data, "--data"), (args.test, "--test")):
        if not folder.is_dir():
            raise SaltorchError(f"{option} {folder}: not a folder")
    if args.threads is not None:
        set_threads(args.threads)
    settings = Settings(str(args.data.resolve()), args.model, args.side, args.epochs, args.batch_size, args.lr,
                        args.validation_fraction, args.seed)
    args.out.mkdir(parents=True, exist_ok=True)
    trained = train(args, settings)
    state, log = trained["state"], trained["log"]
    best = args.out / "best.pt"
    tables = score_test_set(args, settings, best)
    record = {
        "command": "python experiments/train_saliency_cnn.py " + " ".join(sys.argv[1:] if argv is None else argv),
        "model": settings.model,
        "parameters": sum(p.numel() for p in load_learned_map(_learned(settings.model, best)).parameters()),
        "data": settings.data,
        "images_train": trained["train"],
        "images_validation": trained["validation"],
        "side": settings.side,
        "epochs_done": state["epoch"],
        "epochs_planned": settings.epochs,
        "steps": state["steps"],
        "batch_size": settings.batch_size,
        "minutes": round(state["seconds"] / 60, 1),
        "machine": f"{platform.machine()}, {torch.get_num_threads()} threads, {trained['device']}",
        "validation_best_max_f": state["best"],
        "validation": log,
        "test_set": str(args.test),
        "test": tables,
    }
    write_text(args.out / "record.json", json.dumps(record, indent=1) + "\n")
    learned = tables["with_learned"]
    name = next(k for k in learned if k not in tables["hand_made"] and k != "millis")
    print(f"{state['epoch']} epochs, {state['steps']} steps in {state['seconds'] / 60:.1f} min; validation max F "
          f"{state['best']:.3f}; on {args.test.name}: learned max F {learned[name]['max_f']:.3f} S "
          f"{learned[name]['s_measure']:.3f}, hand-made fused {tables['hand_made']['fused']['max_f']:.3f}, fused "
          f"with the learned map {learned['fused']['max_f']:.3f}\n"
          f"use it: fusion.learned.module={settings.model} fusion.learned.checkpoint={best}")
    return 0


def _learned(module: str, checkpoint: Path) -> LearnedMapConfig:
    return LearnedMapConfig(module=module, checkpoint=str(checkpoint))


if __name__ == "__main__":
    sys.exit(main())
