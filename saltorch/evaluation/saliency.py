"""Score the static saliency maps and the detection on images with ground-truth masks.

    python -m saltorch.saliency_eval --images DIR --masks DIR --out DIR [--config YAML] [--save-maps]
                                     [--max-side 320] [--limit N] [--resume] [--skip-bad] [--threads N]
                                     [key=value ...]

For every image (and the mask with the same stem) it computes, at ``--max-side``, the maps ``contrast``,
``center_surround``, ``distribution_segmentation``, ``distribution_gmm``, ``fused`` (the config's fusion),
``crf`` (the detection's mask) and OpenCV's ``opencv_spectral_residual`` as a baseline, brings them back to
the image's size and scores each against the mask with the field's metrics, as pysodmetrics defines them
(:mod:`saltorch.evaluation.saliency_metrics`): max F, mean F and adaptive F (beta^2 = 0.3; max and mean of the
data set's mean F curve over 256 thresholds), MAE, S-measure, max, mean and adaptive E-measure and weighted F;
and the detected box against the mask's box (precision, recall, F of box pixels, [Liu07]).

Out: ``per_image.csv`` (a row per image and map: its per-image scores, and ``best_f``, that image's own best F
over the thresholds, a per-image figure, not the data set's max F), with each image's F and E curves in
``curves/<stem>.npz``, written as each image finishes (curves first), so an interrupted run keeps what it did
and ``--resume`` goes on from there; ``table.csv`` and ``table.md`` (the data set's figures),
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
from saltorch.data.saliency import SaliencyError, SaliencySet
from saltorch.errors import SaltorchError
from saltorch.evaluation.experiment import set_threads
from saltorch.evaluation.metrics import box_pixel_scores
from saltorch.evaluation.saliency_metrics import SALIENCY_SCORES, SaliencyScores, saliency_scores
from saltorch.outputs import write_text
from saltorch.saliency.detection import SalientObjectDetector, salient_box
from saltorch.saliency.fusion import STATIC_FEATURES, StaticSaliency, fuse_maps

__all__ = [
    "ALL_MAPS",
    "BOX_SCORES",
    "FEATURE_MAPS",
    "PER_IMAGE_SCORES",
    "SCORES",
    "EvalError",
    "SaliencyEvaluator",
    "evaluate_folder",
    "mask_box",
    "save_figure",
    "score_maps",
    "summarise",
    "table_csv",
    "table_markdown",
]

FEATURE_MAPS = tuple(name for name in STATIC_FEATURES if name != "distribution")
ALL_MAPS = FEATURE_MAPS + ("fused", "crf", "opencv_spectral_residual")
SCORES = SALIENCY_SCORES  # the data set's figures, a column each of table.csv
PER_IMAGE_SCORES = ("best_f", "adaptive_f", "mae", "s_measure", "adaptive_e", "weighted_f")
BOX_SCORES = ("box_precision", "box_recall", "box_f")


class EvalError(SaltorchError):
    """A problem with one input file; the message names it."""


# -- inputs -----------------------------------------------------------------------------------------------


def mask_box(mask: np.ndarray) -> torch.Tensor:
    """The tight box ``(x, y, w, h)`` of a mask's foreground (above 128 in an 8-bit mask; NaN for an empty one)."""
    foreground = mask > 128 if mask.dtype == np.uint8 else mask.astype(bool)
    return salient_box(torch.from_numpy(foreground)[None, None], 1.0)[0].double()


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
               box: torch.Tensor | None) -> dict[str, dict[str, object]]:
    """The per-image scores of each map (:func:`~saltorch.evaluation.saliency_metrics.saliency_scores`, with its
    F and E curves, and ``best_f``), scored as the 8-bit image it is saved as; on the ``crf`` row, the
    detected box's scores against the mask's box."""
    rows = {}
    for name, value in maps.items():
        scores = saliency_scores(value, mask)
        scores["best_f"] = float(np.max(scores["f_curve"]))
        rows[name] = scores
    if box is not None and "crf" in rows:
        rows["crf"].update(box_pixel_scores(box, mask_box(mask)))
    return rows


# -- outputs ----------------------------------------------------------------------------------------------


def _save_png(path: Path, value: torch.Tensor) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    temporary = path.with_name(f".{path.stem}.partial.png")
    cv2.imwrite(str(temporary), (value.numpy() * 255).round().astype(np.uint8))
    os.replace(temporary, path)


def _save_curves(path: Path, rows: dict[str, dict[str, object]]) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    temporary = path.with_name(f".{path.stem}.partial.npz")
    np.savez(temporary, **{f"{kind}_{name}": np.asarray(scores[f"{kind}_curve"], np.float64)
                           for name, scores in rows.items() for kind in ("f", "e")})
    os.replace(temporary, path)


def _load_curves(path: Path, maps: Sequence[str]) -> dict[str, dict[str, np.ndarray]]:
    try:
        with np.load(path) as stored:
            return {name: {"f_curve": stored[f"f_{name}"], "e_curve": stored[f"e_{name}"]} for name in maps}
    except (OSError, KeyError, ValueError) as error:
        raise EvalError(f"{path}: cannot read this image's curves ({error}); run again without --resume") from None


def summarise(per_image: list[dict], curves: dict[str, dict[str, dict[str, np.ndarray]]],
              maps: Sequence[str]) -> list[dict]:
    """The data set's figures of each map, one row per map in ``maps`` order.

    Args:
        per_image: the rows of ``per_image.csv`` (``image``, ``map``, :data:`PER_IMAGE_SCORES`, box scores).
        curves: image -> map -> ``{"f_curve", "e_curve"}``.
    """
    grouped: dict[str, list[dict]] = defaultdict(list)
    for row in per_image:
        grouped[row["map"]].append(row)
    table = []
    for name in maps:
        rows = grouped.get(name, [])
        if not rows:
            continue
        scores = SaliencyScores()
        for row in rows:
            scores.add(scores={**{k: float(row[k]) for k in PER_IMAGE_SCORES}, **curves[row["image"]][name]})
        summary = {"map": name, "images": len(rows), **scores.results()}
        for key in BOX_SCORES:
            values = [float(r[key]) for r in rows if r.get(key) not in (None, "")]
            summary[key] = sum(values) / len(values) if values else None
        table.append(summary)
    return table


def table_csv(table: list[dict]) -> str:
    lines = [",".join(("map",) + SCORES + BOX_SCORES + ("images",))]
    for row in table:
        cells = [row["map"]] + ["" if row[k] is None else f"{row[k]:.4f}" for k in SCORES + BOX_SCORES]
        lines.append(",".join(cells + [str(row["images"])]))
    return "\n".join(lines) + "\n"


_HEADINGS = {"max_f": "max F", "mean_f": "mean F", "adaptive_f": "adp. F", "mae": "MAE", "s_measure": "S",
             "max_e": "max E", "mean_e": "mean E", "adaptive_e": "adp. E", "weighted_f": "wF",
             "box_precision": "box P", "box_recall": "box R", "box_f": "box F"}


def table_markdown(table: list[dict], title: str, millis: dict[str, float] | None = None) -> str:
    columns = SCORES + BOX_SCORES
    header = "| map | " + " | ".join(_HEADINGS[k] for k in columns) + " | ms per image |"
    lines = [f"### {title}", "", header, "|" + "---|" * (len(columns) + 2)]
    for row in table:
        cells = ["" if row[k] is None else f"{row[k]:.3f}" for k in columns]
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
    masks: Path | None,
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

    Args:
        images: the image folder, with ``masks`` its mask folder (files pair by stem); or, with ``masks`` None,
            a data set's root in a layout of :data:`~saltorch.data.saliency.SALIENCY_LAYOUTS` (DUTS,
            ``images/`` + ``masks/`` ...).
        skip_bad: an image without a mask, or a file that does not decode, is left out with a warning (else it
            stops the run, naming it).

    Returns:
        The summary table (a dict per map) and the median milliseconds per image of each map.
    """
    for folder, option in ((images, "--images"), (masks, "--masks")):
        if folder is not None and not Path(folder).is_dir():
            raise EvalError(f"{option} {folder}: not a folder")
    dataset = SaliencySet(images, masks, skip_unmatched=skip_bad)
    for image in dataset.unmatched:
        print(f"saltorch: skipped: {image}: no mask of this stem in {dataset.masks}", file=sys.stderr)
    indices = range(len(dataset))[:limit]
    set_threads(config.threads)
    out.mkdir(parents=True, exist_ok=True)
    evaluator = SaliencyEvaluator(config, max_side, maps)
    per_image_path = out / "per_image.csv"
    fields = ["image", "map"] + list(PER_IMAGE_SCORES + BOX_SCORES)
    done: list[dict] = []
    if resume and per_image_path.exists():
        with open(per_image_path) as handle:
            reader = csv.DictReader(handle)
            if reader.fieldnames is not None and reader.fieldnames != fields:
                raise EvalError(f"{per_image_path}: its columns are not this version's ({', '.join(fields)}); "
                                "run again without --resume, or with another --out")
            done = list(reader)
    finished = {row["image"] for row in done}
    curves = {image: _load_curves(out / "curves" / f"{Path(image).stem}.npz", evaluator.maps) for image in finished}
    timings: dict[str, list[float]] = defaultdict(list)
    examples = []
    mode = "a" if resume and per_image_path.exists() else "w"
    with open(per_image_path, mode, newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=fields)
        if mode == "w":
            writer.writeheader()
        for index in tqdm(indices, desc="saliency", unit="image", disable=not show_progress, leave=False):
            image_path = dataset[index].image
            if image_path.name in finished and len(examples) >= figure_rows:
                continue
            try:
                image, mask = dataset.load(index)
            except SaliencyError as error:
                if not skip_bad:
                    raise
                print(f"saltorch: skipped: {error}", file=sys.stderr)
                continue
            full, box, millis = evaluator(image)
            if len(examples) < figure_rows:
                examples.append((image_path.stem, image / 255.0, full, mask / 255.0))
            if image_path.name in finished:
                continue
            for name, value in millis.items():
                timings[name].append(value)
            rows = score_maps(full, mask, box)
            _save_curves(out / "curves" / f"{image_path.stem}.npz", rows)  # before its rows: a row has its curves
            curves[image_path.name] = {name: {k: rows[name][k] for k in ("f_curve", "e_curve")} for name in rows}
            for name in evaluator.maps:
                row = {"image": image_path.name, "map": name,
                       **{k: rows[name].get(k, "") for k in PER_IMAGE_SCORES + BOX_SCORES}}
                writer.writerow(row)
                done.append(row)
            handle.flush()
            if save_maps:
                for name, value in full.items():
                    _save_png(out / "maps" / name / f"{image_path.stem}.png", value)
    if not done:
        raise EvalError(f"--images {images}: no image could be scored")
    table = summarise(done, curves, evaluator.maps)
    millis = {name: float(np.median(values)) for name, values in timings.items()}
    write_text(out / "table.csv", table_csv(table))
    title = f"{images} ({len({r['image'] for r in done})} images, long side {max_side}, {config.threads} threads)"
    write_text(out / "table.md", table_markdown(table, title, millis))
    if examples:
        save_figure(out / "figure.png", examples)
    return table, millis

