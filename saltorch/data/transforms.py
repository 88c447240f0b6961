"""Clips made from other clips, for the paper's experiments, and writing any clip as an OTB folder.

* :func:`illumination_ramp_clip`: a global gain or gamma that changes linearly over the clip (Fig. 5's
  illumination change, applied to real clips);
* :func:`splice_clips`: one clip's first frames, then another clip's frames resized to the first's size, so
  the first object "leaves" at the cut and a new one is there (Fig. 7's attention rebuilding on real clips);
* :func:`write_clip`: any clip as an OTB folder (lossless PNG frames, ``groundtruth_rect.txt``), atomically,
  so the evaluation runner (:mod:`saltorch.evaluate`) can track it, and a rerun reuses it.

The wrappers decode lazily, frame by frame, like every clip. They work on the parent's native-size uint8
frames, so the ground truth keeps the parent's float64 native boxes and ``max_side`` still applies once.

Example:
    >>> from saltorch.data import SyntheticClip
    >>> dark = illumination_ramp_clip(SyntheticClip("moving_object", frames=10), "gain", 0.35)
    >>> [round(v, 3) for v in dark.ramp[[0, -1]].tolist()]
    [1.0, 0.35]
"""

from __future__ import annotations

import json
import math
import os
import secrets
import shutil
from collections.abc import Iterator, Mapping
from pathlib import Path

import cv2
import numpy as np
import torch

from saltorch.data.base import Clip
from saltorch.data.groundtruth import write_groundtruth
from saltorch.errors import ClipError
from saltorch.outputs import publish_folder

__all__ = [
    "RAMP_KINDS",
    "IlluminationRampClip",
    "SplicedClip",
    "apply_illumination",
    "illumination_ramp_clip",
    "ramp_values",
    "splice_clips",
    "write_clip",
    "written_description",
]

RAMP_KINDS: tuple[str, ...] = ("gain", "gamma")
"""``gain``: ``I * g`` clipped to [0, 1]; ``gamma``: ``I ** gamma`` (both on intensities in [0, 1])."""

DESCRIPTION_FILE = "clip.json"
"""What :func:`write_clip` made a folder from; a rerun with the same description reuses the folder."""


# -- illumination ramps -----------------------------------------------------------------------------------


def ramp_values(strength: float, frames: int) -> np.ndarray:
    """The per-frame factor of a ramp: linear from 1 on the first frame to ``strength`` on the last.

    Returns:
        ``(frames,)`` float64; ``[1.0]`` for a one-frame clip.
    """
    if frames == 1:
        return np.ones(1)
    return 1.0 + (strength - 1.0) * np.arange(frames) / (frames - 1)


def apply_illumination(frame: np.ndarray, kind: str, value: float) -> np.ndarray:
    """One frame under a global illumination change.

    Args:
        frame: ``(H, W, 3)`` uint8 RGB.
        kind: ``gain`` (intensity times ``value``, clipped to [0, 1]) or ``gamma`` (intensity to the power
            ``value``), on intensities ``I / 255``.
        value: the gain or the exponent, > 0.

    Returns:
        ``(H, W, 3)`` uint8, rounded half up.

    Raises:
        ClipError: an unknown ``kind`` or a ``value`` that is not a finite positive number.
    """
    _check_ramp(kind, value)
    if kind == "gain":  # in 0..255 units: I * 255 * g / 255 would round a half that is exact here
        scaled = np.minimum(frame * float(value), 255.0)
    else:
        scaled = 255.0 * (frame / 255.0) ** float(value)
    return np.floor(scaled + 0.5).astype(np.uint8)


def _check_ramp(kind: str, strength: float) -> None:
    if kind not in RAMP_KINDS:
        raise ClipError(f"kind: got {kind!r}, allowed: {', '.join(RAMP_KINDS)}")
    number = isinstance(strength, (int, float)) and not isinstance(strength, bool)
    if not number or not math.isfinite(strength) or strength <= 0:
        raise ClipError(f"strength: got {strength!r}, allowed: a finite number > 0 (the {kind} on the last frame)")


class IlluminationRampClip(Clip):
    """``clip`` under a global gain or gamma going linearly from 1 on its first frame to ``strength`` on its
    last; see :func:`illumination_ramp_clip`. ``ramp`` ``(T,)`` holds each frame's gain or gamma."""

    def __init__(self, clip: Clip, kind: str, strength: float) -> None:
        _check_ramp(kind, strength)
        super().__init__(clip.max_side)
        self.parent, self.kind, self.strength = clip, kind, float(strength)
        self.name = f"{clip.name}-{kind}{self.strength:g}"
        self.native_size = clip.native_size
        self._native_groundtruth = clip._native_groundtruth
        self.fps = getattr(clip, "fps", None)
        self.ramp = ramp_values(self.strength, len(clip))

    def __len__(self) -> int:
        return len(self.parent)

    def _read(self, start: int, stop: int) -> Iterator[np.ndarray]:
        for index, frame in zip(range(start, stop), self.parent._read(start, stop)):
            yield apply_illumination(frame, self.kind, float(self.ramp[index]))

    @property
    def has_masks(self) -> bool:
        return self.parent.has_masks

    def _read_mask(self, index: int) -> np.ndarray | None:
        return self.parent._read_mask(index)


def illumination_ramp_clip(clip: Clip, kind: str, strength: float) -> IlluminationRampClip:
    """``clip`` under a global illumination ramp (the paper's Fig. 5 illumination change).

    Frame ``t`` of ``T`` gets the factor ``1 + (strength - 1) * t / (T - 1)``: a gain (``I * g`` clipped to
    [0, 1]) or a gamma (``I ** gamma``), on intensities ``I`` in [0, 1], rounded back to 8 bits. The boxes and
    masks are the clip's: only the light changes. ``strength`` 1 gives the clip's own frames.

    Args:
        clip: any clip (cut it first with :meth:`~saltorch.data.base.Clip.slice`: the ramp spans the clip).
        kind: ``gain`` or ``gamma`` (:data:`RAMP_KINDS`).
        strength: the gain or gamma on the last frame, > 0 (e.g. a gain of 0.2: five times darker at the end).

    Raises:
        ClipError: an unknown ``kind`` or a ``strength`` that is not a finite positive number.
    """
    return IlluminationRampClip(clip, kind, strength)


# -- splicing two clips -----------------------------------------------------------------------------------


class SplicedClip(Clip):
    """``first``'s frames ``0 .. cut - 1``, then every frame of ``second`` resized to ``first``'s native size;
    see :func:`splice_clips`.

    Like :class:`~saltorch.data.synthetic.SyntheticClip`'s ``attention_shift``: ``object_boxes`` ``(T, 2, 4)``
    (object 0 the first clip's target, only before the cut; object 1 the second's, only from the cut),
    ``targets`` ``(T,)`` and ``events`` (object 0 ``left`` and object 1 ``entered`` at frame ``cut``).
    """

    def __init__(self, first: Clip, second: Clip, cut: int) -> None:
        if isinstance(cut, bool) or not isinstance(cut, (int, np.integer)) or not 1 <= cut <= len(first):
            raise ClipError(f"cut: got {cut!r}, allowed: an integer in 1..{len(first)} "
                            f"(the frames of {first.name} to keep)")
        if len(second) < 1:
            raise ClipError(f"second: {second.name} has no frames")
        super().__init__(first.max_side)
        self.first, self.second, self.cut = first, second, int(cut)
        self.name = f"{first.name}+{second.name}"
        self.native_size = first.native_size
        self.fps = getattr(first, "fps", None)
        (height, width), (second_height, second_width) = first.native_size, second.native_size
        self._second_factors = np.array([width / second_width, height / second_height] * 2)
        boxes = np.full((len(self), 2, 4), np.nan)
        if first._native_groundtruth is not None:
            boxes[: self.cut, 0] = first._native_groundtruth[: self.cut]
        if second._native_groundtruth is not None:
            boxes[self.cut :, 1] = second._native_groundtruth * self._second_factors
        self._object_boxes = boxes
        shown = np.where(np.arange(len(self)) < self.cut, 0, 1)
        self._targets = np.where(np.isnan(boxes[np.arange(len(self)), shown, 0]), -1, shown)
        if first._native_groundtruth is not None or second._native_groundtruth is not None:
            self._native_groundtruth = boxes[np.arange(len(self)), shown]
        self.events: list[dict] = []
        if self.cut < len(self):
            self.events = [{"frame": self.cut, "event": "left", "object": 0},
                           {"frame": self.cut, "event": "entered", "object": 1}]

    def __len__(self) -> int:
        return self.cut + len(self.second)

    def _resized(self, image: np.ndarray, interpolation: int | None = None) -> np.ndarray:
        height, width = self.native_size
        if image.shape[:2] == (height, width):
            return image
        if interpolation is None:  # area averaging when shrinking (no aliasing), bilinear when enlarging
            interpolation = cv2.INTER_AREA if image.shape[0] * image.shape[1] > height * width else cv2.INTER_LINEAR
        return cv2.resize(image, (width, height), interpolation=interpolation)

    def _read(self, start: int, stop: int) -> Iterator[np.ndarray]:
        if start < self.cut:
            yield from self.first._read(start, min(stop, self.cut))
        if stop > self.cut:
            for frame in self.second._read(max(start, self.cut) - self.cut, stop - self.cut):
                yield self._resized(frame)

    @property
    def object_boxes(self) -> torch.Tensor:
        """``(T, 2, 4)`` float32 ``(x, y, w, h)`` of both objects in yielded pixels; NaN rows where absent."""
        sx, sy = self.scale
        return torch.from_numpy((self._object_boxes * np.array([sx, sy, sx, sy])).astype(np.float32))

    @property
    def targets(self) -> torch.Tensor:
        """``(T,)`` int64: 0 before the cut, 1 from it, -1 where that clip has no box."""
        return torch.from_numpy(self._targets.copy())

    @property
    def has_masks(self) -> bool:
        return self.first.has_masks and self.second.has_masks

    def _read_mask(self, index: int) -> np.ndarray | None:
        if index < self.cut:
            return self.first._read_mask(index)
        mask = self.second._read_mask(index - self.cut)
        return None if mask is None else self._resized(mask.astype(np.uint8), cv2.INTER_NEAREST) > 0


def splice_clips(first: Clip, second: Clip, cut: int) -> SplicedClip:
    """``first``'s first ``cut`` frames, then all of ``second`` (resized to ``first``'s native size, its boxes
    scaled by the same factors per axis): the object tracked in ``first`` is gone at frame ``cut`` and
    ``second``'s is there. The ground truth follows ``first``'s box, then ``second``'s.

    Args:
        first: the clip the track starts on.
        second: the clip that replaces it (cut it first with :meth:`~saltorch.data.base.Clip.slice`).
        cut: frames of ``first`` to keep, in ``1 .. len(first)``.

    Returns:
        A clip of ``cut + len(second)`` frames, named ``<first>+<second>``.

    Raises:
        ClipError: ``cut`` out of range, or ``second`` empty.
    """
    return SplicedClip(first, second, cut)


# -- writing a clip as an OTB folder ----------------------------------------------------------------------


def written_description(folder: str | os.PathLike) -> dict | None:
    """The description :func:`write_clip` stored in ``folder``, None when it holds no clip written by it."""
    try:
        description = json.loads((Path(folder) / DESCRIPTION_FILE).read_text())
    except (OSError, ValueError):
        return None
    return description if isinstance(description, dict) else None


def _native_object_boxes(clip: Clip) -> np.ndarray:
    sx, sy = clip.scale
    return clip.object_boxes.double().numpy() / np.array([sx, sy, sx, sy])


def write_clip(clip: Clip, folder: str | os.PathLike, description: Mapping | None = None) -> bool:
    """Write ``clip`` as an OTB folder at its native size, unless ``folder`` already holds it.

    Layout: ``img/0001.png ...`` (lossless: the frames read back bit-identical), ``groundtruth_rect.txt``
    (when the clip has ground truth), for a clip with ``object_boxes`` one ``object<k>_rect.txt`` per object
    (same format, NaN rows where absent) and ``events.json`` (its ``events``), and ``clip.json``: ``{"name",
    "frames", "description"}``. The folder is built beside ``folder`` under a temporary name and renamed into
    place, so an interrupted write leaves no folder that looks whole.

    Args:
        clip: any clip; its native frames and boxes are written (``max_side`` does not apply).
        folder: the folder to make; its parent is created.
        description: JSON-able record of what the clip was made from. A folder whose ``clip.json`` holds the
            same ``description`` and frame count is kept as it is; another one is replaced.

    Returns:
        Whether the folder was written (False: it was already there).

    Raises:
        ClipError: the folder cannot be written.
    """
    folder = Path(folder)
    record = {"name": clip.name, "frames": len(clip), "description": dict(description or {})}
    record = json.loads(json.dumps(record))  # as it reads back (tuples become lists)
    if written_description(folder) == record and (folder / "img").is_dir():
        return False
    partial = folder.with_name(f".{folder.name}.partial-{os.getpid()}-{secrets.token_hex(4)}")
    try:
        folder.parent.mkdir(parents=True, exist_ok=True)
        for stale in folder.parent.glob(f".{folder.name}.partial-*"):  # left by an interrupted write
            shutil.rmtree(stale, ignore_errors=True)
        (partial / "img").mkdir(parents=True)
        for index, frame in enumerate(clip._read(0, len(clip))):
            path = partial / "img" / f"{index + 1:04d}.png"
            if not cv2.imwrite(str(path), cv2.cvtColor(frame, cv2.COLOR_RGB2BGR)):
                raise ClipError(f"{folder}: cannot write frame {index + 1}")
        if clip._native_groundtruth is not None:
            write_groundtruth(partial / "groundtruth_rect.txt", clip._native_groundtruth)
        if hasattr(clip, "object_boxes"):
            boxes = _native_object_boxes(clip)
            for k in range(boxes.shape[1]):
                write_groundtruth(partial / f"object{k}_rect.txt", boxes[:, k])
        if hasattr(clip, "events"):
            (partial / "events.json").write_text(json.dumps(clip.events) + "\n")
        (partial / DESCRIPTION_FILE).write_text(json.dumps(record, indent=1) + "\n")
        publish_folder(partial, folder)
    except OSError as error:
        raise ClipError(f"{folder}: cannot write the clip ({error})") from None
    finally:
        if partial.exists():
            shutil.rmtree(partial, ignore_errors=True)
    return True
