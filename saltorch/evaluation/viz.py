"""Pictures of a track: the overlay video, the success / precision plots and, without ground truth, the
score and phase over time."""

from __future__ import annotations

import math
import os
from collections.abc import Iterable
from pathlib import Path

import cv2
import matplotlib

matplotlib.use("Agg")  # headless machines: never ask for a display
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import torch  # noqa: E402

from saltorch.evaluation.metrics import PRECISION_THRESHOLDS, SUCCESS_THRESHOLDS  # noqa: E402

__all__ = [
    "GROUNDTRUTH_COLOR",
    "OBJECT_COLORS",
    "PREDICTION_COLOR",
    "draw_box",
    "draw_objects",
    "object_color",
    "plot_curves",
    "plot_precision_comparison",
    "plot_success_comparison",
    "plot_sweep",
    "plot_timeline",
    "save_figure",
    "to_uint8_image",
    "write_overlay_video",
]

PREDICTION_COLOR = (255, 64, 32)  # RGB
GROUNDTRUTH_COLOR = (40, 220, 60)
# one colour per object id (RGB), object 0 in the prediction colour; none is near the ground truth's green
OBJECT_COLORS = (PREDICTION_COLOR, (40, 120, 255), (250, 210, 0), (230, 40, 230), (0, 230, 230), (255, 255, 255),
                 (150, 80, 20), (120, 0, 200))


def object_color(index: int) -> tuple[int, int, int]:
    """The RGB colour of object ``index`` (the palette repeats after ``len(OBJECT_COLORS)`` objects).

    >>> object_color(0) == PREDICTION_COLOR, object_color(1) != object_color(0), object_color(8) == object_color(0)
    (True, True, True)
    """
    return OBJECT_COLORS[index % len(OBJECT_COLORS)]


def to_uint8_image(frame: torch.Tensor) -> np.ndarray:
    """``(3, H, W)`` float in [0, 1] -> ``(H, W, 3)`` uint8 RGB."""
    return (frame.clamp(0, 1) * 255).round().byte().permute(1, 2, 0).cpu().numpy()


def draw_box(image: np.ndarray, box: torch.Tensor | np.ndarray, color: tuple[int, int, int], thickness: int = 2) -> None:
    """Draw ``box`` ``(x, y, w, h)`` on ``image`` ``(H, W, 3)`` RGB in place; a NaN box draws nothing."""
    x, y, w, h = (float(v) for v in box)
    if any(math.isnan(v) for v in (x, y, w, h)):
        return
    cv2.rectangle(image, (round(x), round(y)), (round(x + w) - 1, round(y + h) - 1), color, thickness, cv2.LINE_AA)


def draw_objects(image: np.ndarray, boxes: torch.Tensor | np.ndarray, thickness: int = 2) -> None:
    """Draw every object's box ``(K, 4)`` on ``image`` ``(H, W, 3)`` RGB in place, each in its own
    :func:`object_color` and, when there are several, with its id above the box; NaN boxes draw nothing."""
    boxes = torch.as_tensor(boxes).reshape(-1, 4)
    for k, box in enumerate(boxes):
        color = object_color(k)
        draw_box(image, box, color, thickness)
        x, y = float(box[0]), float(box[1])
        if len(boxes) > 1 and not (math.isnan(x) or math.isnan(y)):
            height = image.shape[0]
            anchor = (max(0, round(x)), min(height - 2, max(11, round(y) - 3)))
            cv2.putText(image, str(k), anchor, cv2.FONT_HERSHEY_SIMPLEX, 0.4, color, 1, cv2.LINE_AA)


def write_overlay_video(
    path: str | Path,
    frames: Iterable[torch.Tensor],
    predicted: torch.Tensor,
    groundtruth: torch.Tensor | None = None,
    fps: float = 25.0,
    labels: list[str] | None = None,
) -> None:
    """Write an mp4 with the estimate (red-orange) and the ground truth (green) drawn on every frame.

    Args:
        frames: streamed ``(3, H, W)`` frames in [0, 1]; only one is held at a time.
        predicted: ``(T, 4)`` boxes in the frames' pixels, or ``(T, K, 4)``: every object in its own colour
            with its id (:func:`draw_objects`).
        groundtruth: ``(T, 4)`` or None.
        labels: optional text per frame (e.g. the phase), drawn in the top-left corner.
    """
    writer = None
    try:
        for index, frame in enumerate(frames):
            image = to_uint8_image(frame).copy()
            if writer is None:
                height, width = image.shape[:2]
                writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"mp4v"), fps, (width, height))
                if not writer.isOpened():
                    raise OSError(f"{path}: OpenCV cannot open an mp4 writer")
            if groundtruth is not None:
                draw_box(image, groundtruth[index], GROUNDTRUTH_COLOR)
            draw_objects(image, predicted[index])  # (T, 4), or (T, K, 4) for several objects
            text = f"{index + 1}" + (f" {labels[index]}" if labels else "")
            cv2.putText(image, text, (4, 14), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (255, 255, 255), 1, cv2.LINE_AA)
            writer.write(cv2.cvtColor(image, cv2.COLOR_RGB2BGR))
    finally:
        if writer is not None:
            writer.release()


def plot_curves(path: str | Path, success: torch.Tensor, precision: torch.Tensor, title: str = "") -> None:
    """Save the OTB success plot (with its AUC) and precision plot (with precision at 20 px) side by side."""
    figure, (left, right) = plt.subplots(1, 2, figsize=(9, 3.6))
    auc = float(success.mean())
    left.plot(SUCCESS_THRESHOLDS.numpy(), success.numpy(), color="tab:red", label=f"AUC {auc:.3f}")
    left.set(xlabel="overlap threshold", ylabel="success rate", title="Success plot", xlim=(0, 1), ylim=(0, 1.02))
    p20 = float(precision[20])
    right.plot(PRECISION_THRESHOLDS.numpy(), precision.numpy(), color="tab:blue", label=f"P@20 {p20:.3f}")
    right.set(xlabel="location error threshold (px)", ylabel="precision", title="Precision plot", xlim=(0, 50), ylim=(0, 1.02))
    right.axvline(20, color="grey", lw=0.8, ls="--")
    for axis in (left, right):
        axis.grid(alpha=0.3)
        axis.legend(loc="lower left" if axis is left else "lower right")
    if title:
        figure.suptitle(title)
    figure.tight_layout()
    figure.savefig(path, dpi=100)
    plt.close(figure)


def plot_timeline(path: str | Path, scores: Iterable[float], phases: list[str], title: str = "") -> None:
    """Without ground truth there are no success or precision curves: the score of the estimate (eq. 12 F)
    per frame instead, each frame's phase shaded behind it. Written atomically (:func:`save_figure`)."""
    scores = np.asarray(list(scores), dtype=float)
    frames = np.arange(1, len(scores) + 1)
    figure, axis = plt.subplots(figsize=(9, 3.2))
    for k, name in enumerate(dict.fromkeys(phases)):
        where = np.array([phase == name for phase in phases])
        axis.fill_between(frames, 0, 1, where=where, step="mid", color=f"C{k + 1}", alpha=0.2, lw=0,
                          transform=axis.get_xaxis_transform(), label=name)
    axis.plot(frames, scores, color="tab:red", lw=1.2, label="score")
    axis.set(xlabel="frame", ylabel="score (eq. 12 F)", xlim=(1, max(len(scores), 2)),
             title=(f"{title}: " if title else "") + "no ground truth, so no success / precision curves")
    axis.grid(alpha=0.3)
    axis.legend(loc="upper right", fontsize=8)
    figure.tight_layout()
    save_figure(figure, path)


# --------------------------------------------------------------------------------------------------------
# several trackers on one plot, and sweeps


def save_figure(figure, path: str | Path, dpi: int = 100) -> None:
    """Save and close ``figure``; written to a temporary file first, so ``path`` is never half a PNG."""
    path = Path(path)
    temporary = path.with_name(f".{path.stem}.partial.png")
    try:
        figure.savefig(temporary, dpi=dpi)
        os.replace(temporary, path)
    finally:
        plt.close(figure)
        temporary.unlink(missing_ok=True)


def _comparison_plot(path, thresholds, curves, score, xlabel, ylabel, title, xlim, marker_at=None) -> None:
    figure, axis = plt.subplots(figsize=(5.2, 4.2))
    # the OTB toolkits list the legend best first, with the score in brackets
    # colours follow the given order, so a tracker has the same colour on every plot
    colors = {name: index for index, name in enumerate(curves)}
    ranked = sorted(curves.items(), key=lambda item: -score(item[1]))
    for name, curve in ranked:
        curve = torch.as_tensor(curve, dtype=torch.float64)
        index = colors[name]
        axis.plot(thresholds.numpy(), curve.numpy(), lw=1.8, color=f"C{index % 10}",
                  ls="-" if index < 10 else "--", label=f"{name} [{score(curve):.3f}]")
    if marker_at is not None:
        axis.axvline(marker_at, color="grey", lw=0.8, ls="--")
    axis.set(xlabel=xlabel, ylabel=ylabel, title=title, xlim=xlim, ylim=(0, 1.02))
    axis.grid(alpha=0.3)
    if ranked:
        axis.legend(loc="lower left" if marker_at is None else "lower right", fontsize=8)
    figure.tight_layout()
    save_figure(figure, path)


def plot_success_comparison(path: str | Path, curves: dict[str, torch.Tensor], title: str = "Success plots of OPE") -> None:
    """One OTB success curve per tracker, the legend ranked by AUC and giving it in brackets.

    Args:
        path: the PNG to write (atomically).
        curves: tracker name -> ``(21,)`` success rates at the thresholds of
            :data:`~saltorch.evaluation.metrics.SUCCESS_THRESHOLDS` (e.g. the mean over clips).
    """
    _comparison_plot(path, SUCCESS_THRESHOLDS, curves, lambda c: float(torch.as_tensor(c).mean()),
                     "overlap threshold", "success rate", title, (0, 1))


def plot_precision_comparison(path: str | Path, curves: dict[str, torch.Tensor], title: str = "Precision plots of OPE") -> None:
    """One OTB precision curve per tracker, the legend ranked by precision at 20 px and giving it in brackets.

    Args:
        path: the PNG to write (atomically).
        curves: tracker name -> ``(51,)`` precisions at the thresholds of
            :data:`~saltorch.evaluation.metrics.PRECISION_THRESHOLDS` (0 to 50 px).
    """
    _comparison_plot(path, PRECISION_THRESHOLDS, curves, lambda c: float(torch.as_tensor(c)[20]),
                     "location error threshold (px)", "precision", title, (0, 50), marker_at=20)


def _is_number(value) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def plot_sweep(
    path: str | Path,
    values: dict[str, list],
    scores: list[float | None],
    score_name: str = "mean success AUC",
    log_keys: Iterable[str] = (),
) -> None:
    """Score against each swept value: one panel per key.

    A key whose values are numbers gets score against value (log x for ``log_keys``), one of other scalars
    (strings, booleans) score against the value as a category, one of 3-vectors summing to 1 (simplex weights)
    a ternary scatter coloured by score, one of other vectors score against each component.

    Args:
        path: the PNG to write (atomically).
        values: key -> one value per point.
        scores: one score per point; ``None`` (a point that failed) is left out.
    """
    log_keys = set(log_keys)
    keys = list(values)
    done = [i for i, s in enumerate(scores) if s is not None]
    best = max(done, key=lambda i: scores[i]) if done else None
    figure, axes = plt.subplots(1, max(len(keys), 1), figsize=(4.2 * max(len(keys), 1), 3.8), squeeze=False)
    for axis, key in zip(axes[0], keys):
        column = [values[key][i] for i in done]
        score = np.array([scores[i] for i in done], dtype=float)
        vectors = bool(column) and all(isinstance(v, (list, tuple)) for v in column)
        if vectors and all(len(v) == 3 and abs(sum(v) - 1) < 1e-6 for v in column):
            _ternary(axis, figure, np.array(column, dtype=float), score, key, done.index(best), score_name)
            continue
        if vectors:
            for component in range(max(len(v) for v in column)):
                xs = [v[component] if component < len(v) else np.nan for v in column]
                axis.scatter(xs, score, s=22, label=f"{key}[{component}]", alpha=0.8)
            axis.legend(fontsize=7)
            axis.set_xlabel(f"{key} components")
        elif all(_is_number(v) for v in column):
            axis.scatter(column, score, s=24, color="tab:blue")
            if best is not None:
                axis.scatter([values[key][best]], [scores[best]], s=120, marker="*", color="tab:red", zorder=3)
            if key in log_keys:
                axis.set_xscale("log")
            axis.set_xlabel(key)
        else:
            labels = list(dict.fromkeys(str(v) for v in column))
            axis.scatter([labels.index(str(v)) for v in column], score, s=24, color="tab:blue")
            if best is not None:
                axis.scatter([labels.index(str(values[key][best]))], [scores[best]], s=120, marker="*",
                             color="tab:red", zorder=3)
            axis.set_xticks(range(len(labels)), labels, rotation=30, fontsize=8)
            axis.set_xlabel(key)
        axis.set_ylabel(score_name)
        axis.grid(alpha=0.3)
    figure.tight_layout()
    save_figure(figure, path)


def _ternary(axis, figure, weights: np.ndarray, score: np.ndarray, key: str, best_at: int, score_name: str) -> None:
    """Points of the 2-simplex on an equilateral triangle, corner k for weight vector e_k."""
    corners = np.array([[0.0, 0.0], [1.0, 0.0], [0.5, math.sqrt(3) / 2]])
    xy = weights @ corners
    axis.plot(*np.vstack([corners, corners[:1]]).T, color="grey", lw=0.8)
    order = np.argsort(score, kind="stable")  # where other keys repeat a point, its best score is drawn on top
    points = axis.scatter(xy[order, 0], xy[order, 1], c=score[order], cmap="viridis", s=60, edgecolors="k",
                          linewidths=0.4)
    axis.scatter(*xy[best_at], s=220, marker="*", facecolors="none", edgecolors="tab:red", linewidths=1.5, zorder=3)
    for k, (cx, cy) in enumerate(corners):
        axis.annotate(f"[{k}] = 1", (cx, cy), textcoords="offset points", fontsize=8,
                      xytext=(0, 6) if k == 2 else (-10 if k == 0 else 10, -12), ha="center")
    axis.set_aspect("equal")
    axis.set_axis_off()
    axis.set_title(key, fontsize=9, pad=16)
    figure.colorbar(points, ax=axis, shrink=0.7, pad=0.08, label=score_name)
