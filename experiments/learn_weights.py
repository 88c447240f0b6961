"""Fit the fusion weights, particle-weight gains and motion noise by gradient descent, and score them.

    python experiments/learn_weights.py --clips DIR --out DIR [--holdout-fraction F] [--max-frames N]
                                        [--max-side S] [--steps K] [--lr LR] [--alpha A] [--loss iou|center]
                                        [--grid-step G] [--seed SEED] [--threads N] [--config YAML]
                                        [key.sub=value ...]

The clip folders under ``--clips`` (default ../shared/data/tracking) are split by ``--seed``: a
``--holdout-fraction`` of them is kept aside for scoring, the rest train. Each clip is read at long side
``--max-side``, its first ``--max-frames`` frames, and its static feature maps are computed once.

1. Training: :class:`saltorch.learning.LearnableTracker` (the plain tracker's differentiable twin: soft
   resampling, reparameterised noise) starts from the config's values and takes ``--steps`` Adam steps on
   the mean :func:`~saltorch.learning.tracking_loss` over the training clips, fresh noise each step.
2. Grid: the fusion weights on a simplex grid (``--grid-step``), each scored on the training clips with the
   plain tracker (mean success AUC); the best point is ``grid_best``.
3. Scoring, on the held-out clips with the plain tracker (:class:`saltorch.tracker.SalientTracker`): the
   paper's weights 0.3 / 0.45 / 0.25, the grid's best and the learned values (fusion weights, gains and
   motion noise as config overrides).

Every plain-tracker run uses the config with ``tracker.init=groundtruth``, ``fusion.weighting=fixed`` and
``fusion.selection=static`` (what the twin models: with the saliency-ratio weights of eq. 11 the fusion
weights only act on the first frame), then the ``key.sub=value`` overrides given here.

Out (``--out``), each file written atomically: ``weights.json`` (the learned values, as config keys, and the
run's settings), ``table.csv`` (rows ``paper``, ``grid_best``, ``learned``; columns ``auc``,
``precision_20``: means over the held-out clips), ``table.md``, ``per_clip.csv``, ``grid.csv`` (each grid
point's mean AUC and precision on the training clips), ``training.csv`` (loss per step on the training clips
and, with fixed noise, on the held-out ones) and ``training_curve.png``. Finished work survives an
interruption: the training state is saved after every step (``training.pt``) and resumed, and every plain
track's scores are kept in ``scores.json`` under a key of its settings, so a rerun redoes only what is missing
or changed.

torch's intra-op threads slow down many times over when other processes share the cores: on a shared machine
use ``--threads 1`` (its cost is in the README, "Differentiable tracking and learning").
"""

from __future__ import annotations

import argparse
import hashlib
import json
import math
import os
import sys
from pathlib import Path

import torch
from tqdm import tqdm

from saltorch.config import load_config
from saltorch.data import open_clip
from saltorch.errors import SaltorchError
from saltorch.evaluate import find_clips
from saltorch.experiment import TRACKING_CLIPS, add_arguments, command, set_threads
from saltorch.learning import LOSSES, LearnableTracker, draw_noise, tracking_loss
from saltorch.metrics import precision_at, success_auc
from saltorch.outputs import write_text
from saltorch.sweep import simplex_grid
from saltorch.tracker import SalientTracker
from saltorch.viz import plt

PAPER_WEIGHTS = [0.3, 0.45, 0.25]
ROWS = ("paper", "grid_best", "learned")
# what the differentiable twin models, forced on every plain-tracker run before the user's overrides
TWIN_OVERRIDES = ["fusion.weighting=fixed", "fusion.selection=static", "output.video=false", "output.plots=false"]


class ClipData:
    """One clip, read once: frames ``(T, 3, H, W)``, ground truth ``(T, 4)`` (working pixels), the plain
    tracker's analysis (the static maps), the twin's frame tables and the scale back to original pixels."""

    def __init__(self, folder: Path, config, max_frames: int, analyzer: SalientTracker, twin: LearnableTracker):
        clip = open_clip(str(folder), max_side=config.data.max_side)
        if max_frames < len(clip):
            clip = clip.slice(0, max_frames)
        if clip.groundtruth is None or torch.isnan(clip.groundtruth[0]).any():
            raise SaltorchError(f"--clips: {folder.name} has no ground-truth box on frame 1 to start from")
        self.name, self.frames = folder.name, clip.batch()
        self.truth = clip.groundtruth.double()
        sx, sy = clip.scale
        self.scale = torch.tensor([sx, sy, sx, sy], dtype=torch.float64)
        with torch.no_grad():
            self.analysis = analyzer.analyze(self.frames)
            self.tables = twin.frame_tables(self.frames)

    @property
    def maps(self) -> torch.Tensor:
        return self.analysis.static


def plain_track(config, data: ClipData) -> torch.Tensor:
    """The plain tracker's boxes ``(T, 4)`` on a clip, reusing its precomputed analysis (the maps do not
    depend on the weights or gains a run changes)."""
    tracker = SalientTracker(config)
    steps = [tracker.init(data.frames[0], data.truth[0], analysis=data.analysis.frame(0))]
    for index in range(1, len(data.frames)):
        steps.append(tracker.step(data.frames[index], analysis=data.analysis.frame(index)))
    return torch.stack([step.box for step in steps]).double()


def _key(*parts) -> str:
    return hashlib.sha1(json.dumps(parts, sort_keys=True).encode()).hexdigest()[:16]


class ScoreCache:
    """Scores of plain tracks by a key of everything that made them, saved after each one (``scores.json``)."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self.scores = json.loads(path.read_text()) if path.exists() else {}

    def get(self, base_overrides: list[str], overrides: list[str], data: ClipData, config_source) -> dict:
        key = _key(config_source, base_overrides, overrides, data.name, len(data.frames))
        if key not in self.scores:
            config = load_config(config_source, [*base_overrides, *overrides])
            boxes = plain_track(config, data) / data.scale
            truth = data.truth / data.scale
            self.scores[key] = {"auc": success_auc(boxes, truth), "precision_20": precision_at(boxes, truth, 20.0)}
            write_text(self.path, json.dumps(self.scores, indent=1) + "\n")
        return self.scores[key]


def _mean(rows: list[dict], name: str) -> float:
    return sum(r[name] for r in rows) / len(rows)


def split_clips(folders: list[Path], fraction: float, seed: int) -> tuple[list[Path], list[Path]]:
    """``(training, held_out)``: ``round(fraction * n)`` clips (at least 1, leaving at least 1) drawn by
    ``seed`` are held out; both lists keep the folders' order."""
    if len(folders) < 2:
        raise SaltorchError(f"--clips: found {len(folders)} clip, need at least 2 (to train and to hold out)")
    order = torch.randperm(len(folders), generator=torch.Generator().manual_seed(seed)).tolist()
    count = min(max(1, round(fraction * len(folders))), len(folders) - 1)
    held = set(order[:count])
    return [f for i, f in enumerate(folders) if i not in held], [f for i, f in enumerate(folders) if i in held]


def train(twin: LearnableTracker, training: list[ClipData], held_out: list[ClipData], args, out: Path) -> list[dict]:
    """Adam on the mean clip loss, resumable from ``training.pt``; returns the log (one dict per step)."""
    optimizer = torch.optim.Adam(twin.parameters(), lr=args.lr)
    state_path = out / "training.pt"
    fingerprint = _key(args.fingerprint, [d.name for d in training])
    log: list[dict] = []
    if state_path.exists():
        saved = torch.load(state_path, weights_only=True)
        if saved["fingerprint"] == fingerprint:
            twin.load_state_dict(saved["model"])
            optimizer.load_state_dict(saved["optimiser"])
            log = saved["log"]
    generator = torch.Generator().manual_seed(args.seed)
    held_draws = {d.name: draw_noise(len(d.frames), twin.num_particles, torch.Generator().manual_seed(args.seed + 1))
                  for d in held_out}
    for _ in range(len(log)):  # the noise of the steps already taken: resume on the same stream
        for data in training:
            draw_noise(len(data.frames), twin.num_particles, generator)
    bar = tqdm(total=args.steps, initial=min(len(log), args.steps), desc="training", unit="step")
    while len(log) < args.steps:
        optimizer.zero_grad()
        losses = []
        for data in training:
            draws = draw_noise(len(data.frames), twin.num_particles, generator)
            boxes = twin(data.maps, data.frames, data.truth[0], draws=draws, tables=data.tables)
            loss = tracking_loss(boxes, data.truth, args.loss) / len(training)
            loss.backward()  # clip by clip: one clip's graph in memory at a time
            losses.append(loss.item() * len(training))
        with torch.no_grad():
            held = [
                tracking_loss(twin(d.maps, d.frames, d.truth[0], draws=held_draws[d.name], tables=d.tables),
                              d.truth, args.loss).item()
                for d in held_out
            ]
        entry = {"step": len(log), "train_loss": sum(losses) / len(losses), "holdout_loss": sum(held) / len(held)}
        optimizer.step()
        log.append(entry)
        temporary = state_path.with_name(f".{state_path.name}.partial")
        torch.save({"fingerprint": fingerprint, "model": twin.state_dict(), "optimiser": optimizer.state_dict(),
                    "log": log}, temporary)
        os.replace(temporary, state_path)
        bar.update()
        bar.set_postfix(train=f"{entry['train_loss']:.3f}", held_out=f"{entry['holdout_loss']:.3f}")
    bar.close()
    return log[: args.steps]


def plot_training(path: Path, log: list[dict], loss: str) -> None:
    figure, axis = plt.subplots(figsize=(6, 4))
    steps = [entry["step"] for entry in log]
    axis.plot(steps, [entry["train_loss"] for entry in log], label="training clips (fresh noise each step)")
    axis.plot(steps, [entry["holdout_loss"] for entry in log], label="held-out clips (fixed noise)")
    axis.set_xlabel("Adam step")
    axis.set_ylabel("1 - IoU" if loss == "iou" else "centre error (px)")
    axis.set_title("LearnableTracker: clip loss during training")
    axis.grid(alpha=0.3)
    axis.legend()
    figure.tight_layout()
    temporary = path.with_name(f".{path.stem}.partial.png")
    figure.savefig(temporary, dpi=100)
    plt.close(figure)
    os.replace(temporary, path)


@command("finished work is kept in the --out folder, the same command goes on")
def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_arguments(parser, clips=TRACKING_CLIPS, out=True, max_frames=60, threads=True,
                  config="config YAML (default: defaults)", overrides="config overrides")
    parser.add_argument("--holdout-fraction", type=float, default=0.3)
    parser.add_argument("--max-side", type=int, default=160)
    parser.add_argument("--steps", type=int, default=25)
    parser.add_argument("--lr", type=float, default=0.05)
    parser.add_argument("--alpha", type=float, default=0.5)
    parser.add_argument("--loss", choices=LOSSES, default="iou")
    parser.add_argument("--grid-step", type=float, default=0.25)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_intermixed_args(argv)
    if not 0.0 < args.holdout_fraction < 1.0:
        raise SaltorchError(f"--holdout-fraction: got {args.holdout_fraction}, allowed: a number in (0, 1)")
    set_threads(args.threads)
    if args.max_frames < 2 or args.steps < 0 or args.lr <= 0 or args.max_side < 16:
        raise SaltorchError("--max-frames >= 2, --steps >= 0, --lr > 0 and --max-side >= 16 expected")
    if not 0.0 < args.grid_step <= 1.0 or abs(1 / args.grid_step - round(1 / args.grid_step)) > 1e-9:
        raise SaltorchError(f"--grid-step: got {args.grid_step}, allowed: 1 / n for an integer n >= 1")
    base = [*TWIN_OVERRIDES, f"data.max_side={args.max_side}", *args.overrides, "tracker.init=groundtruth"]
    if args.threads is not None:  # the plain tracker's analysis and scoring runs at its config's count
        base.append(f"threads={args.threads}")
    config = load_config(args.config, base)
    if config.fusion.selection != "static":
        raise SaltorchError(f"fusion.selection: got {config.fusion.selection!r}, allowed here: 'static' (the "
                            "twin fits the static fusion; motion frames would give it no static maps)")
    if config.fusion.learned.module is not None:
        raise SaltorchError("fusion.learned: a learned map is not fitted here (the plain tracker's analysis "
                            "holds the hand-made maps only); leave fusion.learned.module null")
    count = len(config.fusion.features)
    try:
        twin = LearnableTracker.from_config(config, alpha=args.alpha)
    except ValueError as error:  # the twin learns in log space: a gain or noise of 0 cannot be fitted
        raise SaltorchError(f"--alpha or the config: {error}") from None
    folders = find_clips(args.clips)
    training_folders, held_folders = split_clips(folders, args.holdout_fraction, args.seed)
    args.out.mkdir(parents=True, exist_ok=True)
    analyzer = SalientTracker(config)
    datasets = {}
    for folder in tqdm(folders, desc="maps", unit="clip"):
        datasets[folder.name] = ClipData(folder, config, args.max_frames, analyzer, twin)
    training = [datasets[f.name] for f in training_folders]
    held_out = [datasets[f.name] for f in held_folders]
    args.fingerprint = [str(args.config), base, args.alpha, args.loss, args.lr, args.seed, args.max_frames]
    log = train(twin, training, held_out, args, args.out)
    learned = twin.config_overrides(config)
    values = twin.learned_values()
    settings = {k: getattr(args, k) for k in ("steps", "lr", "alpha", "loss", "seed", "max_frames", "max_side",
                                              "holdout_fraction", "grid_step")}
    write_text(args.out / "weights.json", json.dumps(
        {**values, "overrides": learned, "settings": {**settings, "config": args.config, "overrides": base},
         "training_clips": [d.name for d in training], "held_out_clips": [d.name for d in held_out],
         "final_train_loss": log[-1]["train_loss"] if log else None}, indent=2) + "\n")
    training_lines = ["step,train_loss,holdout_loss"] + [
        f"{e['step']},{e['train_loss']:.5f},{e['holdout_loss']:.5f}" for e in log
    ]
    write_text(args.out / "training.csv", "\n".join(training_lines) + "\n")
    if log:
        plot_training(args.out / "training_curve.png", log, args.loss)

    cache = ScoreCache(args.out / "scores.json")
    points = simplex_grid(count, args.grid_step)
    grid = []
    for point in tqdm(points, desc="grid", unit="point"):
        scores = [cache.get(base, [f"fusion.weights={point}"], d, args.config) for d in training]
        grid.append((point, _mean(scores, "auc"), _mean(scores, "precision_20")))
    best = max(grid, key=lambda row: row[1])[0]
    grid_lines = [",".join([f"w{k}" for k in range(count)] + ["auc", "precision_20"])] + [
        ",".join([f"{w:g}" for w in point] + [f"{auc:.4f}", f"{precision:.4f}"]) for point, auc, precision in grid
    ]
    write_text(args.out / "grid.csv", "\n".join(grid_lines) + "\n")

    paper = PAPER_WEIGHTS if count == 3 else [1.0 / count] * count
    row_overrides = {"paper": [f"fusion.weights={paper}"], "grid_best": [f"fusion.weights={best}"],
                     "learned": learned}
    per_clip, table = ["row,clip,auc,precision_20"], {}
    for row in tqdm(ROWS, desc="held-out", unit="row"):
        scores = [cache.get(base, row_overrides[row], d, args.config) for d in held_out]
        per_clip += [f"{row},{d.name},{s['auc']:.4f},{s['precision_20']:.4f}" for d, s in zip(held_out, scores)]
        table[row] = (_mean(scores, "auc"), _mean(scores, "precision_20"))
    write_text(args.out / "per_clip.csv", "\n".join(per_clip) + "\n")
    write_text(args.out / "table.csv", "row,auc,precision_20\n" + "".join(
        f"{row},{auc:.4f},{precision:.4f}\n" for row, (auc, precision) in table.items()))
    described = {"paper": f"paper {paper}", "grid_best": f"grid best {best}",
                 "learned": "learned " + ", ".join(f"{k.split('.')[-1]}={_short(v)}" for k, v in values.items())}
    markdown = [f"Held-out clips: {', '.join(d.name for d in held_out)} (first {args.max_frames} frames, long side "
                f"{args.max_side}); trained on {len(training)} clips, {len(log)} steps.", "",
                "| row | values | mean AUC | mean precision@20 |", "|---|---|---|---|"]
    markdown += [f"| {row} | {described[row]} | {auc:.3f} | {precision:.3f} |" for row, (auc, precision) in table.items()]
    write_text(args.out / "table.md", "\n".join(markdown) + "\n")
    print("\n".join(markdown))
    return 0


def _short(value) -> str:
    if isinstance(value, list):
        return "[" + ", ".join(f"{v:.3g}" for v in value) + "]"
    return f"{value:.3g}" if math.isfinite(value) else str(value)


if __name__ == "__main__":
    sys.exit(main())
