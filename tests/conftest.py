"""Shared fixtures: where the real data lives, and skipping cleanly when it is absent."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest

from saltorch.evaluation.experiment import SHARED_DATA


@pytest.fixture(scope="session")
def shared_data() -> Path:
    if not SHARED_DATA.is_dir():
        pytest.skip("../shared/data not found: real-data tests need the shared data beside the repo")
    return SHARED_DATA


def _blob_set(root: Path, count: int = 3) -> tuple[Path, Path]:
    """Images of a red ellipse on a textured grey background, with their exact masks."""
    images, masks = root / "images", root / "masks"
    images.mkdir(parents=True), masks.mkdir()
    rng = np.random.default_rng(0)
    for i in range(count):
        background = cv2.GaussianBlur(rng.integers(90, 150, (72, 96, 1)).astype(np.uint8), (0, 0), 2)
        image = np.repeat(background[..., None], 3, axis=2)
        mask = np.zeros((72, 96), np.uint8)
        cv2.ellipse(mask, (30 + 12 * i, 36), (14, 10), 0, 0, 360, 255, -1)
        image[mask > 0] = (40, 30, 210)  # BGR: red
        cv2.imwrite(str(images / f"{i:04d}.jpg"), image)
        cv2.imwrite(str(masks / f"{i:04d}.png"), mask)
    return images, masks


@pytest.fixture
def blob_images():
    """``blob_images(root, count=3) -> (images_dir, masks_dir)``: a tiny salient-object set with exact masks."""
    return _blob_set
