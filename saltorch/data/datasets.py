"""Tracking dataset layouts, detected from the folders: which files of a sequence are its frames and its ground
truth, and which folders under a dataset root are sequences.

- ``trackingnet``: ``<split>/frames/<seq>/0.jpg, 1.jpg ...``; ``<split>/anno/<seq>.txt``, ``x,y,w,h`` in 0-based
  pixels.
- ``vot``: ``<seq>/color/00000001.jpg ...``, or the images in ``<seq>`` itself beside VOT's ``sequence`` file or
  polygon lines; ``groundtruth.txt``, ``x,y,w,h`` or polygons ``x1,y1,...,x4,y4`` (their bounding box) in 0-based
  pixels (VOT's toolkit rasterises them as array indices); a line of NaN, of zeros or of one number is absent.
- ``lasot``: ``<class>/<class>-<n>/img/00000001.jpg ...``; ``groundtruth.txt``, ``x,y,w,h`` 1-based; a frame flagged 1
  in ``full_occlusion.txt`` or ``out_of_view.txt`` is absent.
- ``got10k``: ``<seq>/00000001.jpg ...`` (the images in the folder itself); ``groundtruth.txt``, ``x,y,w,h``
  1-based (GOT-10k's maintainers say so); a frame flagged 1 in ``absence.label``, if there is one, is absent.
- ``otb``: ``<seq>/img/0001.jpg ...`` (or the images in the folder itself); ``groundtruth_rect.txt``, else the first
  ``groundtruth*.txt``, ``x,y,w,h`` 1-based, ``0,0,0,0`` or NaN absent; or no ground truth.

Every file may separate its numbers by commas, tabs or spaces. The layouts are tried in that order
(:data:`LAYOUTS`); the first that fits the folder reads it. An absent frame is a NaN row of ground truth, which
:mod:`saltorch.evaluation.metrics` leaves out of every score (the OTB toolkits' rule). A dataset root is a folder of
sequences (OTB, GOT-10k, VOT), of class folders of sequences (LaSOT), or of TrackingNet splits (``TRAIN_0/frames/...``;
a split folder itself too): :func:`find_sequences`.
"""

from __future__ import annotations

import os
import re
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from saltorch.data.groundtruth import read_flags, read_groundtruth, read_vot_groundtruth
from saltorch.errors import ClipError

__all__ = [
    "IMAGE_EXTENSIONS",
    "LAYOUTS",
    "LAYOUT_SUMMARY",
    "Sequence",
    "detect_layout",
    "find_sequences",
    "image_files",
    "is_image",
    "natural_sort_key",
]

IMAGE_EXTENSIONS = (".jpg", ".jpeg", ".png", ".bmp")
LAYOUT_SUMMARY = ("OTB <seq>/img/*.jpg + groundtruth_rect.txt; GOT-10k <seq>/*.jpg + groundtruth.txt; LaSOT "
                  "<class>/<seq>/img/*.jpg + groundtruth.txt, full_occlusion.txt, out_of_view.txt; VOT <seq>/color/*.jpg "
                  "+ groundtruth.txt; TrackingNet <split>/frames/<seq>/*.jpg + <split>/anno/<seq>.txt")
"""The layouts in one line, for messages."""


def natural_sort_key(path: str | os.PathLike) -> tuple:
    """Sort key that orders numbers inside file names by value, so ``2.jpg`` comes before ``10.jpg``.

    Splitting on digit runs alternates text and number parts, so two keys always compare text with text
    and number with number. The full name breaks ties (``01.jpg`` vs ``1.jpg``).
    """
    name = Path(path).name
    parts = tuple(int(part) if part.isdigit() else part.lower() for part in re.split(r"(\d+)", name))
    return parts, name


def is_image(path: Path) -> bool:
    """Whether ``path`` is a frame file: an image extension, not hidden, a file."""
    # Hidden files are skipped: macOS "._0001.jpg" resource forks carry an image extension but no image.
    return path.suffix.lower() in IMAGE_EXTENSIONS and not path.name.startswith(".") and path.is_file()


def image_files(folder: Path) -> list[Path]:
    """The frame files of ``folder`` in natural name order (none when it is not a folder)."""
    if not folder.is_dir():
        return []
    return sorted((file for file in folder.iterdir() if is_image(file)), key=natural_sort_key)


def _has_images(folder: Path) -> bool:
    # the first image is enough to tell (a sequence folder can hold thousands)
    return folder.is_dir() and any(is_image(file) for file in folder.iterdir())


@dataclass(frozen=True)
class Sequence:
    """A sequence folder as its layout reads it: ``layout`` (a key of :data:`LAYOUTS`), ``folder`` (named as the
    clip), ``frames`` (the folder of its frame files), ``groundtruth`` (its box file, or None)."""

    layout: str
    folder: Path
    frames: Path
    groundtruth: Path | None

    def read_groundtruth(self, path: Path | None = None) -> np.ndarray | None:
        """The boxes ``(T, 4)`` float64, 0-based pixels, NaN rows absent, as the layout reads them (``path``
        instead of its own file: read the OTB way); None without a file.

        Raises:
            ClipError: a malformed file or absence flags, naming the file and line.
        """
        if path is not None:
            return read_groundtruth(path)
        if self.groundtruth is None:
            return None
        return _READERS[self.layout](self)


def _absent(*files: Path) -> np.ndarray | None:
    """The union of the 0/1 flag files that exist (None when none does)."""
    flags = [read_flags(file, "absence flag file") for file in files if file.is_file()]
    if not flags:
        return None
    if len({len(f) for f in flags}) > 1:
        counts = ", ".join(f"{file.name}: {len(f)}" for file, f in zip([p for p in files if p.is_file()], flags))
        raise ClipError(f"{files[0].parent}: the absence flag files give different frame counts ({counts})")
    return np.logical_or.reduce(flags)


_READERS: dict[str, Callable[[Sequence], np.ndarray]] = {
    "trackingnet": lambda s: read_groundtruth(s.groundtruth, one_based=False),
    "vot": lambda s: read_vot_groundtruth(s.groundtruth),
    "lasot": lambda s: read_groundtruth(
        s.groundtruth, absent=_absent(s.folder / "full_occlusion.txt", s.folder / "out_of_view.txt")),
    "got10k": lambda s: read_groundtruth(s.groundtruth, absent=_absent(s.folder / "absence.label")),
    "otb": lambda s: read_groundtruth(s.groundtruth),
}


# -- detection, one function per layout: the sequence, or None when the folder is not one of its -------------------


def _trackingnet(folder: Path) -> Sequence | None:
    annotation = folder.parent.parent / "anno" / f"{folder.name}.txt"
    if folder.parent.name == "frames" and annotation.is_file() and _has_images(folder):
        return Sequence("trackingnet", folder, folder, annotation)
    return None


def _first_line_fields(path: Path) -> int:
    try:
        with open(path, encoding="utf-8-sig") as handle:
            line = handle.readline().strip()
    except (OSError, UnicodeDecodeError):
        return 0
    return len([f for f in re.split(r"\s*,\s*|\s+", line) if f])


def _vot(folder: Path) -> Sequence | None:
    groundtruth = folder / "groundtruth.txt"
    if not groundtruth.is_file():
        return None
    if _has_images(folder / "color"):
        return Sequence("vot", folder, folder / "color", groundtruth)
    # frames in the folder itself: VOT's when it has VOT's sequence file or polygon lines (else GOT-10k's)
    if _has_images(folder) and ((folder / "sequence").is_file() or _first_line_fields(groundtruth) >= 8):
        return Sequence("vot", folder, folder, groundtruth)
    return None


def _lasot(folder: Path) -> Sequence | None:
    groundtruth = folder / "groundtruth.txt"
    flags = (folder / "full_occlusion.txt").is_file() or (folder / "out_of_view.txt").is_file()
    if groundtruth.is_file() and flags and _has_images(folder / "img"):
        return Sequence("lasot", folder, folder / "img", groundtruth)
    return None


def _got10k(folder: Path) -> Sequence | None:
    groundtruth = folder / "groundtruth.txt"
    if groundtruth.is_file() and not (folder / "img").is_dir() and _has_images(folder):
        return Sequence("got10k", folder, folder, groundtruth)
    return None


def _otb(folder: Path) -> Sequence | None:
    frames = folder / "img" if (folder / "img").is_dir() else folder
    if not _has_images(frames):
        return None
    preferred = folder / "groundtruth_rect.txt"
    if preferred.is_file():
        return Sequence("otb", folder, frames, preferred)
    # OTB ships groundtruth_rect.1.txt etc. for two-target sequences: the first
    candidates = sorted(folder.glob("groundtruth*.txt"), key=natural_sort_key)
    return Sequence("otb", folder, frames, candidates[0] if candidates else None)


LAYOUTS: dict[str, Callable[[Path], Sequence | None]] = {
    "trackingnet": _trackingnet,
    "vot": _vot,
    "lasot": _lasot,
    "got10k": _got10k,
    "otb": _otb,
}
"""Layout name -> its detector ``folder -> Sequence | None``, in the order they are tried (the module docstring).

>>> list(LAYOUTS)
['trackingnet', 'vot', 'lasot', 'got10k', 'otb']
"""


def detect_layout(folder: str | os.PathLike) -> Sequence | None:
    """The first layout of :data:`LAYOUTS` that ``folder`` is a sequence of, or None (not a sequence folder:
    no frames where any layout keeps them)."""
    folder = Path(folder)
    if not folder.is_dir():
        return None
    for detect in LAYOUTS.values():
        sequence = detect(folder)
        if sequence is not None:
            return sequence
    return None


def _subfolders(folder: Path) -> list[Path]:
    return sorted((p for p in folder.iterdir() if p.is_dir() and not p.name.startswith(".")), key=natural_sort_key)


def find_sequences(root: str | os.PathLike) -> list[Path]:
    """The sequence folders under a dataset root, in natural name order: ``root`` itself when it is a sequence;
    else its sub-folders that are sequences (OTB, GOT-10k, VOT), the sequences in the others (LaSOT's class
    folders), and those of ``frames/`` in a TrackingNet split (``root`` or its sub-folders). Hidden folders are
    left out. Empty when none is found."""
    root = Path(root)
    if not root.is_dir():
        return []
    if detect_layout(root) is not None:
        return [root]
    if (root / "frames").is_dir():  # a TrackingNet split
        return [s for s in _subfolders(root / "frames") if detect_layout(s) is not None]
    found = []
    for child in _subfolders(root):
        if detect_layout(child) is not None:
            found.append(child)
        elif (child / "frames").is_dir():
            found += [s for s in _subfolders(child / "frames") if detect_layout(s) is not None]
        else:
            found += [s for s in _subfolders(child) if detect_layout(s) is not None]
    return found
