"""Pictures of a track: the overlay video and the success / precision plots."""

from __future__ import annotations

import math
from collections.abc import Iterable
from pathlib import Path

import cv2
import matplotlib

matplotlib.use("Agg")  # headless machines: never ask for a display
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import torch  # noqa: E402

from saltorch.metrics import PRECISION_THRESHOLDS, SUCCESS_THRESHOLDS  # noqa: E402

PREDICTION_COLOUR = (255, 64, 32)  # RGB
GROUNDTRUTH_COLOUR = (40, 220, 60)


def to_uint8_image(frame: torch.Tensor) -> np.ndarray:
    """``(3, H, W)`` float in [0, 1] -> ``(H, W, 3)`` uint8 RGB."""
    return (frame.clamp(0, 1) * 255).round().byte().permute(1, 2, 0).cpu().numpy()


def draw_box(image: np.ndarray, box: torch.Tensor | np.ndarray, colour: tuple[int, int, int], thickness: int = 2) -> None:
    """Draw ``box`` ``(x, y, w, h)`` on ``image`` ``(H, W, 3)`` RGB in place; a NaN box draws nothing."""
    x, y, w, h = (float(v) for v in box)
    if any(math.isnan(v) for v in (x, y, w, h)):
        return
    cv2.rectangle(image, (round(x), round(y)), (round(x + w) - 1, round(y + h) - 1), colour, thickness, cv2.LINE_AA)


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
        predicted: ``(T, 4)`` boxes in the frames' pixels.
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
                draw_box(image, groundtruth[index], GROUNDTRUTH_COLOUR)
            draw_box(image, predicted[index], PREDICTION_COLOUR)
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
