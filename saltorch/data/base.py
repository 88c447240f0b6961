"""The clip interface every source (folder, video, glob, synthetic) implements.

A clip streams its frames: only the frames asked for are decoded, so a long clip is never held in memory
whole. Frames come out as float32 RGB tensors in [0, 1], shape ``(3, H, W)`` one at a time or ``(B, 3, H, W)``
as a batch, already resized to the clip's ``max_side``. Ground truth is a ``(T, 4)`` float32 tensor of
``(x, y, w, h)`` boxes in 0-based pixels of the resized frames, a row of NaN where the target is absent.

A frame that does not decode in the middle of a clip stops the read with a :class:`ClipError` naming it, or,
with :attr:`Clip.on_bad_frame` ``"skip"`` or ``"hold"`` (the config's ``data.on_bad_frame``), is left out of
what :meth:`Clip.frames` yields or replaced by the last good frame; :attr:`Clip.bad_frames` records which.
"""

from __future__ import annotations

import abc
import os
from collections.abc import Iterator, Sequence

import cv2
import numpy as np
import torch

from saltorch.errors import ClipError

__all__ = [
    "ON_BAD_FRAME",
    "Clip",
    "ClipSlice",
    "frame_tensor",
    "resized_size",
    "to_native_pixels",
    "to_working_pixels",
]

ON_BAD_FRAME = ("stop", "skip", "hold")  # what a frame that does not decode does (data.on_bad_frame)


def resized_size(height: int, width: int, max_side: int | None) -> tuple[int, int]:
    """The ``(H, W)`` a frame of ``height x width`` gets when its long side is capped at ``max_side``.

    Frames are only ever shrunk; ``None`` or a cap above the long side keeps the size.
    """
    if max_side is None or max(height, width) <= max_side:
        return height, width
    scale = max_side / max(height, width)
    return max(1, round(height * scale)), max(1, round(width * scale))


def decode_image_file(path: os.PathLike | str, flags: int = cv2.IMREAD_COLOR, what: str = "image",
                      error: type[Exception] = ClipError) -> np.ndarray:
    """An image file decoded by OpenCV (``cv2.imdecode`` ``flags``); ``error`` naming the file (and ``what``
    it is) when it cannot be read or does not decode."""
    # from bytes, not cv2.imread: tells "cannot read" from "does not decode" and copes with any file name
    try:
        data = np.fromfile(path, dtype=np.uint8)
    except OSError as failure:
        raise error(f"{path}: cannot read the {what} ({failure.strerror or failure})") from None
    image = cv2.imdecode(data, flags) if data.size else None
    if image is None:
        raise error(f"{path}: {what} does not decode")
    return image


def frame_tensor(frame: np.ndarray, size: tuple[int, int]) -> torch.Tensor:
    """A decoded frame ``(H0, W0, 3)`` uint8 RGB as the trackers take it: ``(3, H, W)`` float32 in [0, 1] at
    ``size`` ``(H, W)`` (OpenCV's area resampling when the size differs). Every clip's frames, and those a
    toolkit hands over (:mod:`saltorch.integrations.got10k`), come through here, so they are equal to the bit.
    """
    height, width = size
    if frame.shape[:2] != (height, width):
        frame = cv2.resize(frame, (width, height), interpolation=cv2.INTER_AREA)
    # converted in numpy: torch would spread this small copy over its threads for no gain
    chw = np.ascontiguousarray(frame.transpose(2, 0, 1), dtype=np.float32)
    chw /= np.float32(255.0)
    return torch.from_numpy(chw)


def to_working_pixels(boxes: np.ndarray, scale: tuple[float, float]) -> torch.Tensor:
    """Boxes ``(..., 4)`` in original pixels (float64) -> float32 boxes in the resized frames' pixels, scaled by
    ``scale`` ``(sx, sy)`` in float64 and rounded once (the start box of every path is made alike)."""
    sx, sy = scale
    factors = np.array([sx, sy, sx, sy], dtype=np.float64)
    return torch.from_numpy((np.asarray(boxes, dtype=np.float64) * factors).astype(np.float32))


def to_native_pixels(boxes: torch.Tensor, scale: tuple[float, float]) -> torch.Tensor:
    """Boxes ``(..., 4)`` in the resized frames' pixels -> float64 boxes in original pixels (the one conversion
    back, for every result written)."""
    sx, sy = scale
    return boxes.double() / torch.tensor([sx, sy, sx, sy], dtype=torch.float64)


class Clip(abc.ABC):
    """A sequence of frames with optional ground-truth boxes and masks.

    Subclasses implement :meth:`__len__`, :meth:`_read` (native-size uint8 RGB frames) and set
    ``name``, ``native_size`` (H, W before resizing) and ``_native_groundtruth`` (``(T, 4)`` float array in
    0-based native pixels, NaN rows absent, or ``None``). Resizing and conversion happen here, once.

    Args:
        max_side: cap on the long side of the frames; boxes are scaled by the same factors.
    """

    name: str
    native_size: tuple[int, int]
    _native_groundtruth: np.ndarray | None = None
    groundtruth_file: "os.PathLike | None" = None  # the file the ground truth was read from, for messages
    on_bad_frame: str = "stop"  # one of ON_BAD_FRAME

    def __init__(self, max_side: int | None = None) -> None:
        if max_side is not None and max_side < 16:
            raise ClipError(f"max_side must be at least 16 pixels, got {max_side}")
        self.max_side = max_side

    # -- what a subclass provides ------------------------------------------------------------------------
    @abc.abstractmethod
    def __len__(self) -> int: ...

    @abc.abstractmethod
    def _read(self, start: int, stop: int) -> Iterator[np.ndarray]:
        """Yield frames ``start .. stop - 1`` as ``(H, W, 3)`` uint8 RGB arrays at native size."""

    def _read_mask(self, index: int) -> np.ndarray | None:
        """The ``(H, W)`` bool mask of frame ``index`` at native size, or ``None`` when the clip has none."""
        return None

    # -- frames that do not decode -----------------------------------------------------------------------
    @property
    def bad_frames(self) -> dict[int, str]:
        """The frames read so far that did not decode: 0-based index -> ``"skipped"`` or ``"held"``."""
        return self.__dict__.setdefault("_bad_frames", {})

    def _on_bad_frame(self, index: int, error: ClipError, held: np.ndarray | None) -> np.ndarray | None:
        """What a subclass's :meth:`_read` yields for frame ``index`` that failed with ``error``: raise
        (``stop``), nothing (``skip``) or the last good frame (``hold``: ``held``, else the nearest good
        frame before ``index``)."""
        if self.on_bad_frame not in ON_BAD_FRAME:
            raise ClipError(f"on_bad_frame: got {self.on_bad_frame!r}, allowed: one of {ON_BAD_FRAME}")
        if self.on_bad_frame == "stop":
            raise ClipError(f"{error} (frame {index + 1} of {self.name}; data.on_bad_frame: skip or hold go on)") from None
        if self.on_bad_frame == "skip":
            self.bad_frames[index] = "skipped"
            return None
        if held is None:
            held = self._good_frame_before(index, error)
        self.bad_frames[index] = "held"
        return held

    def _good_frame_before(self, index: int, error: ClipError) -> np.ndarray:
        for earlier in range(index - 1, -1, -1):
            if earlier not in self.bad_frames:
                frames = list(self._read(earlier, earlier + 1))
                if frames and earlier not in self.bad_frames:
                    return frames[0]
        raise ClipError(f"{error} (frame {index + 1}; data.on_bad_frame: hold, but no earlier frame decodes)")

    # -- derived, shared by every source -----------------------------------------------------------------
    @property
    def frame_size(self) -> tuple[int, int]:
        """``(H, W)`` of the frames this clip yields (after ``max_side``)."""
        return resized_size(*self.native_size, self.max_side)

    @property
    def scale(self) -> tuple[float, float]:
        """``(sx, sy)``: yielded size over native size."""
        (h0, w0), (h, w) = self.native_size, self.frame_size
        return w / w0, h / h0

    @property
    def groundtruth(self) -> torch.Tensor | None:
        """``(T, 4)`` float32 boxes ``(x, y, w, h)``, 0-based pixels of the yielded frames; NaN rows absent."""
        if self._native_groundtruth is None:
            return None
        return to_working_pixels(self._native_groundtruth, self.scale)

    def start_box(self, shift: Sequence[float] = (0.0, 0.0)) -> torch.Tensor | None:
        """Frame 1's ground-truth box ``(4,)`` in the yielded frames' pixels, its x and y moved by ``shift``
        original pixels first (``data.start_shift``: OTB's spatial robustness check); ``None`` without one.
        With no shift it is :attr:`groundtruth`'s first row to the bit.

        >>> from saltorch.data import SyntheticClip
        >>> clip = SyntheticClip("moving_object", seed=0, frames=2, size=(100, 200), max_side=100)
        >>> (clip.start_box((1.0, -1.0)) - clip.start_box()).tolist()
        [0.5, -0.5, 0.0, 0.0]
        """
        if self._native_groundtruth is None or np.isnan(self._native_groundtruth[0]).any():
            return None
        box = np.array(self._native_groundtruth[0], dtype=np.float64)
        box[:2] += np.asarray(shift, dtype=np.float64)
        return to_working_pixels(box, self.scale)

    def to_native(self, boxes: torch.Tensor) -> torch.Tensor:
        """Boxes ``(..., 4)`` in this clip's yielded pixels -> float64 boxes in its original frames' pixels (the
        one conversion back, for every result file written).

        >>> from saltorch.data import SyntheticClip
        >>> clip = SyntheticClip("moving_object", seed=0, frames=2, size=(100, 200), max_side=100)
        >>> clip.scale, clip.to_native(torch.tensor([10.0, 10.0, 20.0, 5.0])).tolist()
        ((0.5, 0.5), [20.0, 20.0, 40.0, 10.0])
        """
        return to_native_pixels(boxes, self.scale)

    @property
    def native_groundtruth(self) -> torch.Tensor | None:
        """``(T, 4)`` float64 ground truth in the original frames' pixels, as read (not :attr:`groundtruth`
        scaled back: a float32 round trip can move an IoU across a threshold); ``None`` without one."""
        if self._native_groundtruth is None:
            return None
        return torch.from_numpy(np.asarray(self._native_groundtruth, dtype=np.float64))

    @property
    def has_masks(self) -> bool:
        return False

    def groundtruth_line(self, index: int) -> str:
        """Where frame ``index``'s (0-based) ground-truth box comes from, for messages: ``<file> line <n>``, or
        ``<clip name> ground truth, frame <n>`` when it was not read from a file (a synthetic clip)."""
        if self.groundtruth_file is not None:
            return f"{self.groundtruth_file} line {index + 1}"
        return f"{self.name} ground truth, frame {index + 1}"

    def _to_tensor(self, frame: np.ndarray) -> torch.Tensor:
        return frame_tensor(frame, self.frame_size)

    def _check_range(self, start: int, stop: int | None) -> tuple[int, int]:
        n = len(self)
        stop = n if stop is None else stop
        if not 0 <= start <= stop <= n:
            raise ClipError(f"{self.name}: frame range {start}:{stop} is outside 0:{n}")
        return start, stop

    def frames(self, start: int = 0, stop: int | None = None) -> Iterator[torch.Tensor]:
        """Stream frames ``start .. stop - 1``, each ``(3, H, W)`` float32 in [0, 1]."""
        start, stop = self._check_range(start, stop)
        for frame in self._read(start, stop):
            yield self._to_tensor(frame)

    def __iter__(self) -> Iterator[torch.Tensor]:
        return self.frames()

    def frame(self, index: int) -> torch.Tensor:
        """Frame ``index`` as ``(3, H, W)`` float32 in [0, 1]."""
        frame = next(self.frames(index, index + 1), None)
        if frame is None:  # on_bad_frame: skip
            raise ClipError(f"{self.name}: frame {index + 1} does not decode (skipped)")
        return frame

    def batch(self, start: int = 0, stop: int | None = None) -> torch.Tensor:
        """Frames ``start .. stop - 1`` stacked as ``(B, 3, H, W)`` float32 in [0, 1] (fewer than ``stop - start``
        when ``on_bad_frame`` is ``"skip"`` and some did not decode)."""
        start, stop = self._check_range(start, stop)
        height, width = self.frame_size
        out = torch.empty(stop - start, 3, height, width)
        count = 0
        for count, frame in enumerate(self.frames(start, stop), start=1):
            out[count - 1] = frame
        return out if count == stop - start else out[:count]

    def batches(self, batch_size: int) -> Iterator[torch.Tensor]:
        """Stream the whole clip as consecutive ``(B, 3, H, W)`` batches of at most ``batch_size`` frames."""
        if batch_size < 1:
            raise ClipError(f"batch_size must be positive, got {batch_size}")
        for start in range(0, len(self), batch_size):
            yield self.batch(start, min(start + batch_size, len(self)))

    def mask(self, index: int) -> torch.Tensor | None:
        """``(1, H, W)`` bool mask of frame ``index`` at the yielded size, or ``None`` without masks."""
        mask = self._read_mask(index)
        if mask is None:
            return None
        height, width = self.frame_size
        if mask.shape != (height, width):
            mask = cv2.resize(mask.astype(np.uint8), (width, height), interpolation=cv2.INTER_NEAREST) > 0
        return torch.from_numpy(np.ascontiguousarray(mask)).unsqueeze(0)

    def slice(self, start: int = 0, stop: int | None = None) -> "Clip":
        """Frames ``start .. stop - 1`` of this clip as a clip of their own (ground truth and masks sliced to
        match); nothing is decoded until its frames are asked for."""
        start, stop = self._check_range(start, stop)
        return ClipSlice(self, start, stop)

    def __repr__(self) -> str:
        height, width = self.frame_size
        gt = "with" if self._native_groundtruth is not None else "without"
        return f"{type(self).__name__}({self.name!r}, {len(self)} frames, {width}x{height}, {gt} ground truth)"


class ClipSlice(Clip):
    """A contiguous run of another clip's frames; see :meth:`Clip.slice`."""

    def __init__(self, parent: Clip, start: int, stop: int) -> None:
        super().__init__(parent.max_side)
        self.parent, self.start, self.stop = parent, start, stop
        self.name = parent.name if (start, stop) == (0, len(parent)) else f"{parent.name}_{start}-{stop}"
        self.native_size = parent.native_size
        if parent._native_groundtruth is not None:
            self._native_groundtruth = parent._native_groundtruth[start:stop]
        self.fps = getattr(parent, "fps", None)

    def __len__(self) -> int:
        return self.stop - self.start

    @property
    def on_bad_frame(self) -> str:  # the parent reads the frames
        return self.parent.on_bad_frame

    @on_bad_frame.setter
    def on_bad_frame(self, value: str) -> None:
        self.parent.on_bad_frame = value

    @property
    def bad_frames(self) -> dict[int, str]:
        return {i - self.start: s for i, s in self.parent.bad_frames.items() if self.start <= i < self.stop}

    def _read(self, start: int, stop: int) -> Iterator[np.ndarray]:
        return self.parent._read(self.start + start, self.start + stop)

    @property
    def has_masks(self) -> bool:
        return self.parent.has_masks

    def groundtruth_line(self, index: int) -> str:
        return self.parent.groundtruth_line(self.start + index)

    def _read_mask(self, index: int) -> np.ndarray | None:
        return self.parent._read_mask(self.start + index)
