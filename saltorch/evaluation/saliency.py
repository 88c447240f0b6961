"""Score the static saliency maps and the detection on images with ground-truth masks.

    python -m saltorch.saliency_eval --images DIR --masks DIR --out DIR [--config YAML] [--save-maps]
                                     [--max-side 320] [--limit N] [--resume] [--skip-bad] [--threads N]
                                     [key=value ...]

For every image (and the mask with the same stem) it computes, at ``--max-side``, the maps ``contrast``,
``center_surround``, ``distribution_segmentation``, ``distribution_gmm``, ``fused`` (the config's fusion),
``crf`` (the detection's mask) and OpenCV's ``opencv_spectral_residual`` as a baseline, brings them back to
the image's size and scores each against the mask: MAE, maximum F-measure (beta^2 = 0.3) and ROC AUC, and
the detected box against the mask's box (precision, recall, F of box pixels, [Liu07]).

Out: ``per_image.csv`` (a row per image and map, appended as each image finishes, so an interrupted run
keeps what it did and ``--resume`` goes on from there), ``table.csv`` and ``table.md`` (means over images),
``figure.png`` (image / maps / mask rows) and, with ``--save-maps``, ``maps/<map>/<stem>.png``.

The maps are computed at the config's ``threads`` (torch and OpenCV; PyTorch's resizing rounds differently at
each count, so the count is part of the config, as for tracking), named in ``table.md``'s title; ``--threads
N`` is the override ``threads=N``.
"""

from __future__ import annotations

import csv
import os
import sys
import time
from collections import defaultdict
from collections.abc import Sequence
from pathlib import Path

import cv2
import numpy as np
import torch
import torch.nn.functional as F
from tqdm import tqdm

from saltorch.config import Config
from saltorch.errors import SaltorchError
from saltorch.evaluation.experiment import set_threads
from saltorch.evaluation.metrics import (
    box_pixel_scores,
    max_f_measure,
    mean_absolute_error,
    roc_auc,
)
from saltorch.outputs import write_text
from saltorch.saliency.detection import SalientObjectDetector, salient_box
from saltorch.saliency.fusion import STATIC_FEATURES, StaticSaliency, fuse_maps

__all__ = [
    "ALL_MAPS",
    "BOX_SCORES",
    "FEATURE_MAPS",
    "IMAGE_EXTENSIONS",
    "SCORES",
    "EvalError",
    "SaliencyEvaluator",
    "evaluate_folder",
    "find_pairs",
    "mask_box",
    "read_pair",
    "save_figure",
    "score_maps",
    "summarise",
    "table_csv",
    "table_markdown",
]

FEATURE_MAPS = tuple(name for name in STATIC_FEATURES if name != "distribution")
ALL_MAPS = FEATURE_MAPS + ("fused", "crf", "opencv_spectral_residual")
SCORES = ("mae", "max_f", "roc_auc")
BOX_SCORES = ("box_precision", "box_recall", "box_f")
IMAGE_EXTENSIONS = (".jpg", ".jpeg", ".png", ".bmp")


class EvalError(SaltorchError):
    """A problem with one input file; the message names it."""


# -- inputs -----------------------------------------------------------------------------------------------


def find_pairs(images: Path, masks: Path) -> list[tuple[Path, Path | None]]:
    """Every image in ``images`` with the mask of the same stem in ``masks`` (None where it is missing)."""
    for folder, what in ((images, "--images"), (masks, "--masks")):
        if not folder.is_dir():
            raise EvalError(f"{what} {folder}: not a folder")
    files = sorted(p for p in images.iterdir() if p.suffix.lower() in IMAGE_EXTENSIONS and not p.name.startswith("."))
    if not files:
        raise EvalError(f"--images {images}: no images ({', '.join(IMAGE_EXTENSIONS)})")
    by_stem = {p.stem: p for p in masks.iterdir() if p.suffix.lower() in IMAGE_EXTENSIONS}
    return [(image, by_stem.get(image.stem)) for image in files]


def read_pair(image_path: Path, mask_path: Path | None) -> tuple[np.ndarray, np.ndarray]:
    """``(H, W, 3)`` uint8 RGB image and ``(H, W)`` bool mask; EvalError naming the file on any problem."""
    if mask_path is None:
        raise EvalError(f"{image_path}: no mask with this stem")
    image = cv2.imread(str(image_path), cv2.IMREAD_COLOR)
    if image is None:
        raise EvalError(f"{image_path}: cannot read the image")
    mask = cv2.imread(str(mask_path), cv2.IMREAD_GRAYSCALE)
    if mask is None:
        raise EvalError(f"{mask_path}: cannot read the mask")
    if mask.shape != image.shape[:2]:
        raise EvalError(
            f"{mask_path}: mask is {mask.shape[1]}x{mask.shape[0]}, image {image_path.name} is "
            f"{image.shape[1]}x{image.shape[0]}"
        )
    return cv2.cvtColor(image, cv2.COLOR_BGR2RGB), mask > 127


def mask_box(mask: np.ndarray) -> torch.Tensor:
    """The tight box ``(x, y, w, h)`` of a mask (NaN for an empty mask)."""
    return salient_box(torch.from_numpy(mask)[None, None], 1.0)[0].double()


# -- maps -------------------------------------------------------------------------------------------------


class SaliencyEvaluator:
    """Computes every map of :data:`ALL_MAPS` for one image, at a working size, back at the image's size.

    ``fused`` and ``crf`` are the tracker's own: :meth:`StaticSaliency.from_config
    <saltorch.saliency.fusion.StaticSaliency.from_config>` (``fusion.features`` with ``fusion.weights``, and
    ``fusion.learned`` when it names a module, whose map then gets a row of its own under its name) and the
    :class:`~saltorch.saliency.detection.SalientObjectDetector` of the ``detection`` section.
    """

    def __init__(self, config: Config, max_side: int | None = 320, maps: Sequence[str] = ALL_MAPS) -> None:
        unknown = sorted(set(maps) - set(ALL_MAPS))
        if unknown:
            raise EvalError(f"maps: unknown {unknown}, known: {', '.join(ALL_MAPS)}")
        self.config, self.max_side, self.maps = config, max_side, list(maps)
        self.fusion: StaticSaliency | None = None
        self.rows: dict[str, str] = {}  # the fusion's feature name -> the row its map is scored on
        if {"fused", "crf"} & set(self.maps):
            self.fusion = StaticSaliency.from_config(config)
            method = config.features.distribution.method
            self.rows = {n: f"distribution_{method}" if n == "distribution" else n for n in self.fusion.names}
            if self.fusion.learned_map is not None:
                self.maps.insert(len([m for m in self.maps if m in FEATURE_MAPS]), self.fusion.names[-1])
        extra = [n for n in FEATURE_MAPS if n in self.maps and n not in self.rows.values()]
        self.extra = StaticSaliency(config.features, extra, [1.0] * len(extra)) if extra else None
        self.detector = SalientObjectDetector(config.detection)
        self.spectral_residual = cv2.saliency.StaticSaliencySpectralResidual_create()

    @torch.no_grad()
    def __call__(self, image: np.ndarray) -> tuple[dict[str, torch.Tensor], torch.Tensor | None, dict[str, float]]:
        """Maps ``{name: (H, W) float in [0, 1]}`` at the image's size, the detected box (image pixels) and the
        milliseconds each map took."""
        height, width = image.shape[:2]
        working = image
        scale = 1.0
        if self.max_side is not None and max(height, width) > self.max_side:
            scale = self.max_side / max(height, width)
            working = cv2.resize(image, (round(width * scale), round(height * scale)), interpolation=cv2.INTER_AREA)
        frame = torch.from_numpy(working).permute(2, 0, 1).float().div(255)[None]
        out: dict[str, torch.Tensor] = {}
        millis: dict[str, float] = {}

        def timed(name: str, compute) -> torch.Tensor:
            started = time.perf_counter()
            value = compute()
            millis[name] = (time.perf_counter() - started) * 1000
            return value

        for stage, rows in ((self.extra, None), (self.fusion, self.rows)):
            if stage is None:
                continue
            for name, operator in stage.operators.items():
                row = name if rows is None else rows[name]
                out[row] = timed(row, lambda op=operator: op(frame))
            if stage.learned_map is not None:
                name = stage.names[-1]
                out[name] = timed(name, lambda: stage.learned_feature(frame))
        box = None
        if self.fusion is not None:
            stack = torch.cat([out[self.rows.get(name, name)] for name in self.fusion.names], dim=1)
            weights = self.fusion.weights
            fused = timed("fused", lambda: fuse_maps(stack, weights))
            if "fused" in self.maps:
                out["fused"] = fused
            if "crf" in self.maps:
                mask, boxes = timed("crf", lambda: self.detector(stack, frame, weights))
                out["crf"] = mask.float()
                box = boxes[0].double() / scale
        out = {name: value for name, value in out.items() if name in self.maps}
        if "opencv_spectral_residual" in self.maps:
            started = time.perf_counter()
            ok, residual = self.spectral_residual.computeSaliency(cv2.cvtColor(working, cv2.COLOR_RGB2BGR))
            millis["opencv_spectral_residual"] = (time.perf_counter() - started) * 1000
            residual = (torch.from_numpy(np.asarray(residual, dtype=np.float32)) if ok
                        else torch.zeros(working.shape[:2]))
            low, high = residual.min(), residual.max()
            residual = (residual - low) / (high - low) if high > low else torch.zeros_like(residual)
            out["opencv_spectral_residual"] = residual[None, None]
        full = {}
        for name, value in out.items():
            mode = "nearest" if name == "crf" else "bilinear"
            resized = F.interpolate(value.float(), size=(height, width), mode=mode,
                                    **({} if mode == "nearest" else {"align_corners": False}))
            full[name] = resized[0, 0].clamp(0, 1)
        return full, box, millis


def score_maps(maps: dict[str, torch.Tensor], mask: np.ndarray,
               box: torch.Tensor | None) -> dict[str, dict[str, float]]:
    """Scores of each map (and of the detected box, on the ``crf`` row) against the mask."""
    truth = torch.from_numpy(mask)
    rows = {}
    for name, value in maps.items():
        # maps are scored as the 8-bit images they are saved as
        quantized = (value * 255).round() / 255
        rows[name] = {
            "mae": mean_absolute_error(quantized, truth),
            "max_f": max_f_measure(quantized, truth),
            "roc_auc": roc_auc(quantized, truth),
        }
    if box is not None and "crf" in rows:
        rows["crf"].update(box_pixel_scores(box, mask_box(mask)))
    return rows


# -- outputs ----------------------------------------------------------------------------------------------


def _save_png(path: Path, value: torch.Tensor) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    temporary = path.with_name(f".{path.stem}.partial.png")
    cv2.imwrite(str(temporary), (value.numpy() * 255).round().astype(np.uint8))
    os.replace(temporary, path)


def summarise(per_image: list[dict], maps: Sequence[str]) -> list[dict]:
    """Mean of every score over images, one row per map in ``maps`` order."""
    grouped: dict[str, list[dict]] = defaultdict(list)
    for row in per_image:
        grouped[row["map"]].append(row)
    table = []
    for name in maps:
        rows = grouped.get(name, [])
        if not rows:
            continue
        summary = {"map": name, "images": len(rows)}
        for key in SCORES + BOX_SCORES:
            values = [float(r[key]) for r in rows if r.get(key) not in (None, "")]
            summary[key] = sum(values) / len(values) if values else None
        table.append(summary)
    return table


def table_csv(table: list[dict]) -> str:
    lines = ["map,mae,max_f,roc_auc,box_precision,box_recall,box_f,images"]
    for row in table:
        cells = [row["map"]] + ["" if row[k] is None else f"{row[k]:.4f}" for k in SCORES + BOX_SCORES]
        lines.append(",".join(cells + [str(row["images"])]))
    return "\n".join(lines) + "\n"


def table_markdown(table: list[dict], title: str, millis: dict[str, float] | None = None) -> str:
    header = "| map | MAE | max F | ROC AUC | box P | box R | box F | ms per image |"
    lines = [f"### {title}", "", header, "|---|---|---|---|---|---|---|---|"]
    for row in table:
        cells = ["" if row[k] is None else f"{row[k]:.3f}" for k in SCORES + BOX_SCORES]
        ms = "" if not millis or row["map"] not in millis else f"{millis[row['map']]:.1f}"
        lines.append(f"| {row['map']} | " + " | ".join(cells) + f" | {ms} |")
    return "\n".join(lines) + "\n"


def save_figure(path: Path, examples: list[tuple[str, np.ndarray, dict[str, torch.Tensor], np.ndarray]]) -> None:
    """Rows of image / each map / mask for the first images."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = list(examples[0][2])
    columns = 2 + len(names)
    figure, axes = plt.subplots(len(examples), columns, figsize=(1.6 * columns, 1.3 * len(examples)), squeeze=False)
    for row, (stem, image, maps, mask) in enumerate(examples):
        panels = [("image", image)] + [(n, maps[n].numpy()) for n in names] + [("mask", mask)]
        for column, (label, panel) in enumerate(panels):
            axis = axes[row, column]
            axis.imshow(panel, cmap=None if panel.ndim == 3 else "gray", vmin=0, vmax=1)
            axis.set_xticks([]), axis.set_yticks([])
            if row == 0:
                axis.set_title(label.replace("distribution_", "dist. ")
                               .replace("opencv_spectral_residual", "spectral res."), fontsize=7)
        axes[row, 0].set_ylabel(stem, fontsize=7)
    figure.tight_layout()
    temporary = path.with_name(f".{path.stem}.partial.png")
    figure.savefig(temporary, dpi=110)
    plt.close(figure)
    os.replace(temporary, path)


def evaluate_folder(
    images: Path,
    masks: Path,
    out: Path,
    config: Config,
    maps: Sequence[str] = ALL_MAPS,
    max_side: int | None = 320,
    limit: int | None = None,
    save_maps: bool = False,
    resume: bool = False,
    skip_bad: bool = False,
    figure_rows: int = 6,
    show_progress: bool = True,
) -> tuple[list[dict], dict[str, float]]:
    """Score every map on every image of ``images``; write the outputs into ``out``.

    Returns:
        The summary table (a dict per map) and the median milliseconds per image of each map.
    """
    pairs = find_pairs(images, masks)[:limit]
    set_threads(config.threads)
    out.mkdir(parents=True, exist_ok=True)
    evaluator = SaliencyEvaluator(config, max_side, maps)
    per_image_path = out / "per_image.csv"
    fields = ["image", "map"] + list(SCORES + BOX_SCORES)
    done: list[dict] = []
    if resume and per_image_path.exists():
        with open(per_image_path) as handle:
            done = list(csv.DictReader(handle))
    finished = {row["image"] for row in done}
    timings: dict[str, list[float]] = defaultdict(list)
    examples = []
    mode = "a" if resume and per_image_path.exists() else "w"
    with open(per_image_path, mode, newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=fields)
        if mode == "w":
            writer.writeheader()
        for image_path, mask_path in tqdm(pairs, desc="saliency", unit="image", disable=not show_progress, leave=False):
            if image_path.name in finished and len(examples) >= figure_rows:
                continue
            try:
                image, mask = read_pair(image_path, mask_path)
            except EvalError as error:
                if not skip_bad:
                    raise
                print(f"saltorch: skipped: {error}", file=sys.stderr)
                continue
            full, box, millis = evaluator(image)
            if len(examples) < figure_rows:
                examples.append((image_path.stem, image / 255.0, full, mask))
            if image_path.name in finished:
                continue
            for name, value in millis.items():
                timings[name].append(value)
            rows = score_maps(full, mask, box)
            for name in evaluator.maps:
                row = {"image": image_path.name, "map": name, **{k: rows[name].get(k, "") for k in SCORES + BOX_SCORES}}
                writer.writerow(row)
                done.append(row)
            handle.flush()
            if save_maps:
                for name, value in full.items():
                    _save_png(out / "maps" / name / f"{image_path.stem}.png", value)
    if not done:
        raise EvalError(f"--images {images}: no image could be scored")
    table = summarise(done, evaluator.maps)
    millis = {name: float(np.median(values)) for name, values in timings.items()}
    write_text(out / "table.csv", table_csv(table))
    title = f"{images} ({len({r['image'] for r in done})} images, long side {max_side}, {config.threads} threads)"
    write_text(out / "table.md", table_markdown(table, title, millis))
    if examples:
        save_figure(out / "figure.png", examples)
    return table, millis

