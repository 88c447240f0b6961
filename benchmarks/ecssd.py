"""The ECSSD images and masks of ../shared/data, as the saliency benchmark scripts load them."""

from __future__ import annotations

import cv2
import numpy as np
import torch

from saltorch.evaluation.experiment import ECSSD


def load_ecssd(count: int, long_side: int = 320) -> list[tuple[torch.Tensor, np.ndarray]]:
    """The first ``count`` images (sorted by name) as ``(image (1, 3, H, W) RGB in [0, 1], mask (H, W) bool)``,
    resized so the long side is ``long_side`` (area for the image, nearest for the mask)."""
    pairs = []
    for image_path in sorted((ECSSD / "images").glob("*.jpg"))[:count]:
        image = cv2.cvtColor(cv2.imread(str(image_path)), cv2.COLOR_BGR2RGB)
        mask = cv2.imread(str(ECSSD / "masks" / f"{image_path.stem}.png"), cv2.IMREAD_GRAYSCALE)
        height, width = image.shape[:2]
        scale = long_side / max(height, width)
        size = (round(width * scale), round(height * scale))
        image = cv2.resize(image, size, interpolation=cv2.INTER_AREA)
        mask = cv2.resize(mask, size, interpolation=cv2.INTER_NEAREST) > 127
        pairs.append((torch.from_numpy(image).permute(2, 0, 1)[None].float() / 255.0, mask))
    return pairs
