"""Live frames: a webcam (or any source OpenCV's ``VideoCapture`` opens) read one frame at a time.

A stream has no length and no ground truth; the tracker's streaming API (``init`` / ``step``) consumes it.
Frames come as ``(3, H, W)`` float32 RGB in [0, 1], their long side capped at ``max_side`` as a clip's are.
"""

from __future__ import annotations

from collections.abc import Iterator

import cv2
import numpy as np
import torch

from saltorch.data.base import resized_size
from saltorch.errors import ClipError

__all__ = [
    "CameraStream",
    "parse_source",
]


def parse_source(text: str) -> int | str:
    """A webcam index for an all-digit ``text`` (``"0"``), else the text itself (a path or a URL)."""
    text = text.strip()
    return int(text) if text.isdigit() else text


class CameraStream:
    """Frames from a camera index or a stream address, yielded as they arrive.

    Args:
        source: a webcam index (``0`` is the first camera) or anything ``cv2.VideoCapture`` opens (a video
            file, an RTSP or HTTP address).
        max_side: cap on the long side of the yielded frames.
        max_frames: stop after this many frames (``None``: until the source ends or the reader stops).

    Attributes:
        native_frame: the last frame yielded, as read: ``(H, W, 3)`` uint8 BGR at native size (what a
            recording of the source keeps, so that its boxes are in the original pixels).

    Raises:
        ClipError: the source cannot be opened or gives no first frame.
    """

    def __init__(self, source: int | str, max_side: int | None = None, max_frames: int | None = None) -> None:
        if max_side is not None and max_side < 16:
            raise ClipError(f"max_side must be at least 16 pixels, got {max_side}")
        self.source, self.max_side, self.max_frames = source, max_side, max_frames
        self.name = f"camera{source}" if isinstance(source, int) else f"stream-{_stem(source)}"
        # OpenCV warns on stderr for every back end that fails to open a camera; the error below says it once
        previous = cv2.utils.logging.getLogLevel()
        cv2.utils.logging.setLogLevel(cv2.utils.logging.LOG_LEVEL_ERROR)
        try:
            self._capture = cv2.VideoCapture(source)
        finally:
            cv2.utils.logging.setLogLevel(previous)
        if not self._capture.isOpened():
            self._capture.release()
            what = f"webcam {source}" if isinstance(source, int) else f"stream {source}"
            raise ClipError(f"{what}: cannot be opened (no such camera, or OpenCV cannot read it)")
        ok, first = self._capture.read()
        if not ok or first is None:
            self._capture.release()
            raise ClipError(f"{self.name}: opened, but gave no frame")
        self._first: np.ndarray | None = first
        self.native_frame: np.ndarray = first
        self.native_size = first.shape[:2]
        self.fps = float(self._capture.get(cv2.CAP_PROP_FPS) or 0.0) or None
        self.groundtruth = None

    @property
    def frame_size(self) -> tuple[int, int]:
        return resized_size(*self.native_size, self.max_side)

    @property
    def scale(self) -> tuple[float, float]:
        """``(sx, sy)`` from native to yielded pixels."""
        height, width = self.frame_size
        return width / self.native_size[1], height / self.native_size[0]

    def _to_tensor(self, bgr: np.ndarray) -> torch.Tensor:
        height, width = self.frame_size
        if bgr.shape[:2] != (height, width):
            bgr = cv2.resize(bgr, (width, height), interpolation=cv2.INTER_AREA)
        rgb = np.ascontiguousarray(bgr[..., ::-1].transpose(2, 0, 1), dtype=np.float32)
        rgb /= np.float32(255.0)
        return torch.from_numpy(rgb)

    def __iter__(self) -> Iterator[torch.Tensor]:
        count = 0
        try:
            while self.max_frames is None or count < self.max_frames:
                if self._first is not None:
                    frame, self._first = self._first, None
                else:
                    ok, frame = self._capture.read()
                    if not ok or frame is None:
                        return
                    if frame.shape[:2] != self.native_size:
                        raise ClipError(f"{self.name}: frame {count + 1} changed size to {frame.shape[:2]}")
                count += 1
                self.native_frame = frame
                yield self._to_tensor(frame)
        finally:
            self.close()

    def close(self) -> None:
        self._capture.release()


def _stem(source: str) -> str:
    tail = source.rstrip("/").rsplit("/", 1)[-1]
    return tail.rsplit(".", 1)[0] or "source"
