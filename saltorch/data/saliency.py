"""Salient-object image sets: images with their ground-truth masks, in the layouts the field ships them.

- DUTS (``DUTS-TR-Image/`` with ``DUTS-TR-Mask/``, ``DUTS-TE-Image/`` with ``DUTS-TE-Mask/``), as the
  official release unpacks;
- ``images/`` with ``masks/`` (ECSSD as redistributed, and most others: HKU-IS, DUT-OMRON, PASCAL-S ...),
  also ``Image(s)/`` with ``GT/``, ``Mask(s)/`` or ``ground_truth_mask/``;
- any two folders given, whose files pair by stem (``0001.jpg`` with ``0001.png``).

Masks are kept as they are stored: 8-bit grey, soft where the data set's masks are soft (resized DUTS), so a
training loss can use them as they are; a metric binarises them as it defines (the field's, above 128:
:mod:`saltorch.evaluation.saliency_metrics`).
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from saltorch.data.base import decode_image_file
from saltorch.data.datasets import IMAGE_EXTENSIONS
from saltorch.errors import SaltorchError

__all__ = [
    "SALIENCY_LAYOUTS",
    "SaliencyError",
    "SaliencyPair",
    "SaliencySet",
    "find_saliency_folders",
    "read_image",
    "read_pair",
    "read_mask",
]

SALIENCY_LAYOUTS: dict[str, tuple[tuple[str, ...], tuple[str, ...]]] = {
    "duts-tr": (("DUTS-TR-Image",), ("DUTS-TR-Mask",)),
    "duts-te": (("DUTS-TE-Image",), ("DUTS-TE-Mask",)),
    "images-masks": (("images", "Images", "Image", "imgs", "Imgs"),
                     ("masks", "Masks", "Mask", "GT", "gt", "ground_truth_mask")),
}
"""Layout name -> (image folder names, mask folder names) under a data set's root, tried in this order."""


class SaliencyError(SaltorchError):
    """A problem with one file or folder of a saliency set; the message names it."""


@dataclass(frozen=True)
class SaliencyPair:
    """An image and its mask, by path (``name`` is the image's file name)."""

    image: Path
    mask: Path

    @property
    def name(self) -> str:
        return self.image.name


def read_image(path: Path) -> np.ndarray:
    """``(H, W, 3)`` uint8 RGB; :class:`SaliencyError` naming the file if it cannot be read or decoded."""
    return cv2.cvtColor(decode_image_file(path, cv2.IMREAD_COLOR, "image", SaliencyError), cv2.COLOR_BGR2RGB)


def read_mask(path: Path) -> np.ndarray:
    """``(H, W)`` uint8 grey, as stored (a colour mask is greyed; a 16-bit one scaled to 8 bits)."""
    mask = decode_image_file(path, cv2.IMREAD_UNCHANGED, "mask", SaliencyError)
    if mask.ndim == 3:
        mask = cv2.cvtColor(mask[..., :3], cv2.COLOR_BGR2GRAY)
    if mask.dtype == np.uint16:
        mask = (mask.astype(np.float64) / 257).round().astype(np.uint8)
    elif mask.dtype == bool:
        mask = mask.astype(np.uint8) * 255
    elif mask.dtype != np.uint8:
        raise SaliencyError(f"{path}: mask of {mask.dtype}, expected 8- or 16-bit grey")
    return mask


def read_pair(pair: SaliencyPair) -> tuple[np.ndarray, np.ndarray]:
    """``(H, W, 3)`` uint8 RGB image and ``(H, W)`` uint8 mask as stored.

    Raises:
        SaliencyError: a file that does not decode, or a mask of another size than its image.
    """
    image, mask = read_image(pair.image), read_mask(pair.mask)
    if mask.shape != image.shape[:2]:
        raise SaliencyError(f"{pair.mask}: mask is {mask.shape[1]}x{mask.shape[0]}, image {pair.image.name} is "
                            f"{image.shape[1]}x{image.shape[0]}")
    return image, mask


def _files(folder: Path) -> list[Path]:
    return sorted(p for p in folder.iterdir() if p.suffix.lower() in IMAGE_EXTENSIONS and not p.name.startswith("."))


def find_saliency_folders(root: Path) -> tuple[Path, Path, str]:
    """The image and mask folders of a data set's ``root`` and its layout's name (:data:`SALIENCY_LAYOUTS`).

    Raises:
        SaliencyError: ``root`` is not a folder, or holds none of the layouts.
    """
    root = Path(root)
    if not root.is_dir():
        raise SaliencyError(f"{root}: not a folder")
    for layout, (image_names, mask_names) in SALIENCY_LAYOUTS.items():
        images = next((root / n for n in image_names if (root / n).is_dir()), None)
        masks = next((root / n for n in mask_names if (root / n).is_dir()), None)
        if images is not None and masks is not None:
            return images, masks, layout
    known = "; ".join(f"{'|'.join(i)}/ with {'|'.join(m)}/" for i, m in SALIENCY_LAYOUTS.values())
    raise SaliencyError(f"{root}: no image and mask folders ({known}); or give the two folders")


class SaliencySet:
    """The image / mask pairs of a saliency data set, in file-name order.

    Args:
        images: a data set's root (its layout is found: :func:`find_saliency_folders`), or its image folder.
        masks: the mask folder, when ``images`` is the image folder.
        skip_unmatched: leave out an image without a mask (with its name in :attr:`unmatched`) instead of
            stopping.

    Raises:
        SaliencyError: a folder that is missing or holds no images, or (unless ``skip_unmatched``) an image
            without a mask of its stem; the message names it.

    Example:
        >>> import tempfile
        >>> root = Path(tempfile.mkdtemp())
        >>> for folder in ("DUTS-TR-Image", "DUTS-TR-Mask"):
        ...     (root / folder).mkdir()
        >>> _ = cv2.imwrite(str(root / "DUTS-TR-Image" / "a.jpg"), np.zeros((4, 6, 3), np.uint8))
        >>> _ = cv2.imwrite(str(root / "DUTS-TR-Mask" / "a.png"), np.full((4, 6), 200, np.uint8))
        >>> dataset = SaliencySet(root)
        >>> dataset.layout, len(dataset), dataset.load(0)[1].max()
        ('duts-tr', 1, np.uint8(200))
    """

    def __init__(self, images: str | Path, masks: str | Path | None = None, skip_unmatched: bool = False) -> None:
        if masks is None:
            self.images, self.masks, self.layout = find_saliency_folders(Path(images))
        else:
            self.images, self.masks, self.layout = Path(images), Path(masks), "folders"
            for folder, what in ((self.images, "images"), (self.masks, "masks")):
                if not folder.is_dir():
                    raise SaliencyError(f"{folder}: not a folder ({what})")
        files = _files(self.images)
        if not files:
            raise SaliencyError(f"{self.images}: no images ({', '.join(IMAGE_EXTENSIONS)})")
        by_stem: dict[str, Path] = {}
        for path in _files(self.masks):
            if path.stem in by_stem:
                raise SaliencyError(f"{path}: a second mask of stem {path.stem!r} (beside {by_stem[path.stem].name})")
            by_stem[path.stem] = path
        self.pairs: list[SaliencyPair] = []
        self.unmatched: list[Path] = []
        for image in files:
            mask = by_stem.get(image.stem)
            if mask is None:
                if not skip_unmatched:
                    raise SaliencyError(f"{image}: no mask of this stem in {self.masks}")
                self.unmatched.append(image)
                continue
            self.pairs.append(SaliencyPair(image, mask))

    def __len__(self) -> int:
        return len(self.pairs)

    def __iter__(self) -> Iterator[SaliencyPair]:
        return iter(self.pairs)

    def __getitem__(self, index: int) -> SaliencyPair:
        return self.pairs[index]

    def load(self, index: int) -> tuple[np.ndarray, np.ndarray]:
        """Pair ``index`` read (:func:`read_pair`)."""
        return read_pair(self.pairs[index])
