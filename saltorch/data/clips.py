"""Clips read from disk: an image folder (a sequence of OTB, GOT-10k, LaSOT, VOT or TrackingNet, detected by
:mod:`saltorch.data.datasets`; DAVIS-style masks), a video file, or an image glob.

Every clip decodes lazily: construction reads only the first frame (for the size) and the ground truth,
and :meth:`~saltorch.data.base.Clip.frames` decodes one frame at a time. Use :func:`open_clip` to pick the
right class from a path.
"""

from __future__ import annotations

import glob
import os
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path

import cv2
import numpy as np

from saltorch.data.base import Clip, decode_image_file
from saltorch.data.datasets import (
    IMAGE_EXTENSIONS,
    LAYOUT_SUMMARY,
    detect_layout,
    find_sequences,
    image_files,
    is_image,
    natural_sort_key,
)
from saltorch.data.groundtruth import check_boxes_in_frame, read_groundtruth
from saltorch.errors import ClipError

__all__ = [
    "IMAGE_EXTENSIONS",
    "VIDEO_EXTENSIONS",
    "FolderClip",
    "GlobClip",
    "VideoClip",
    "natural_sort_key",
    "open_clip",
]

VIDEO_EXTENSIONS = (".mp4", ".avi", ".mov", ".mkv", ".m4v", ".mpg", ".mpeg", ".wmv")
_GLOB_CHARACTERS = frozenset("*?[")


def _load_groundtruth(path: Path, num_frames: int, frame_size: tuple[int, int],
                      read: Callable[[Path], np.ndarray] = read_groundtruth) -> np.ndarray:
    """Read a ground-truth file with ``read`` and check it against the clip: one box per frame, each touching
    the frame."""
    boxes = read(path)
    if len(boxes) == 1 and num_frames > 1:
        raise ClipError(f"{path}: 1 box for {num_frames} frames (only the first frame's, as in a test split: saltorch "
                        "needs a box per frame)")
    if len(boxes) != num_frames:
        raise ClipError(f"{path}: {len(boxes)} boxes for {num_frames} frames")
    check_boxes_in_frame(boxes, frame_size, str(path))
    return boxes


class _ImageListClip(Clip):
    """A clip made of a sorted list of image files (shared by :class:`FolderClip` and :class:`GlobClip`).

    Args:
        name: the clip's name.
        files: the frame files, in frame order (non-empty).
        max_side: cap on the long side of the yielded frames.
        groundtruth: ground-truth file, or ``None`` for a clip without boxes.
        read: reads ``groundtruth`` into ``(T, 4)`` 0-based boxes, NaN rows absent (default: the OTB format).
    """

    def __init__(self, name: str, files: Sequence[Path], max_side: int | None, groundtruth: Path | None,
                 read: Callable[[Path], np.ndarray] = read_groundtruth) -> None:
        super().__init__(max_side)
        self.name = name
        self.files = list(files)
        # The first frame fixes the size every other frame must have.
        self.native_size = decode_image_file(self.files[0], cv2.IMREAD_COLOR).shape[:2]
        self._native_groundtruth = (
            None if groundtruth is None else _load_groundtruth(groundtruth, len(self), self.native_size, read)
        )
        self.groundtruth_file = groundtruth

    def __len__(self) -> int:
        return len(self.files)

    def _decode_frame(self, index: int) -> np.ndarray:
        """Frame ``index`` as an ``(H, W, 3)`` uint8 RGB array (grey and 16-bit images are converted)."""
        path = self.files[index]
        bgr = decode_image_file(path, cv2.IMREAD_COLOR)
        if bgr.shape[:2] != self.native_size:
            height, width = self.native_size
            raise ClipError(
                f"{path}: frame is {bgr.shape[1]}x{bgr.shape[0]}, but the clip's first frame {self.files[0].name} "
                f"is {width}x{height}"
            )
        return cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)

    def _read(self, start: int, stop: int) -> Iterator[np.ndarray]:
        held = None  # the last good frame of this read (on_bad_frame: hold)
        for index in range(start, stop):
            try:
                frame = self._decode_frame(index)
            except ClipError as error:
                frame = self._on_bad_frame(index, error, held)
                if frame is None:
                    continue
            else:
                held = frame
            yield frame


class FolderClip(_ImageListClip):
    """A sequence folder of a tracking dataset, its layout detected (:func:`saltorch.data.datasets.detect_layout`:
    OTB, GOT-10k, LaSOT, VOT, TrackingNet), optionally with DAVIS-style masks.

    The OTB layout (``img/`` may be left out: the images can sit in the folder itself)::

        Couple/
            img/0001.jpg ...           frames (.jpg .jpeg .png .bmp), natural name order
            groundtruth_rect.txt       optional, one x,y,w,h line per frame, 1-based
            masks/0001.png ...         optional, 0/255 masks named like the frames

    Args:
        path: the folder; its name is the clip's name.
        max_side: cap on the long side of the yielded frames; boxes and masks follow.
        groundtruth: ground-truth file (OTB format) to use instead of the layout's own. Without it the layout's
            file is read its way (OTB: ``groundtruth_rect.txt``, else the first ``groundtruth*.txt``, as OTB ships
            ``groundtruth_rect.1.txt`` etc. for two-target sequences), else the clip has no ground truth.

    Attributes:
        layout: the layout's name, a key of :data:`saltorch.data.datasets.LAYOUTS`.

    Raises:
        ClipError: the folder does not exist or matches no layout (no frames where any keeps them), the first
            frame does not decode, or the ground truth is malformed, has a line count other than the frame
            count, or a box off the frame.
    """

    def __init__(
        self, path: str | os.PathLike, max_side: int | None = None, groundtruth: str | os.PathLike | None = None
    ) -> None:
        self.path = Path(path)
        if not self.path.exists():
            raise ClipError(f"{self.path} does not exist")
        if not self.path.is_dir():
            raise ClipError(f"{self.path} is not a folder")
        sequence = detect_layout(self.path)
        if sequence is None:
            raise ClipError(_no_layout(self.path))
        self.layout = sequence.layout
        files = image_files(sequence.frames)
        groundtruth_path = Path(groundtruth) if groundtruth is not None else sequence.groundtruth
        # Masks are matched to frames by file stem (masks/0007.png belongs to img/0007.jpg).
        mask_folder = self.path / "masks"
        self._mask_files = (
            {file.stem: file for file in mask_folder.iterdir() if is_image(file)} if mask_folder.is_dir() else {}
        )
        # resolve(): the name of "." or "seq/" is the folder's own name.
        super().__init__(self.path.resolve().name, files, max_side, groundtruth_path,
                         lambda path: sequence.read_groundtruth(path if groundtruth is not None else None))

    @property
    def has_masks(self) -> bool:
        return bool(self._mask_files)

    def _read_mask(self, index: int) -> np.ndarray | None:
        """The ``(H, W)`` bool mask of frame ``index`` at native size, ``None`` when the folder has no masks."""
        if not self._mask_files:
            return None
        frame_file = self.files[index]
        mask_file = self._mask_files.get(frame_file.stem)
        if mask_file is None:
            raise ClipError(f"{self.path / 'masks'}: no mask for frame {index} ({frame_file.name})")
        mask = decode_image_file(mask_file, cv2.IMREAD_GRAYSCALE)
        if mask.shape != self.native_size:
            raise ClipError(
                f"{mask_file}: mask is {mask.shape[1]}x{mask.shape[0]}, but the frames are "
                f"{self.native_size[1]}x{self.native_size[0]}"
            )
        # Any non-zero value is foreground: 0/255 binary masks and the grey levels of DAVIS palette PNGs.
        return mask > 0


class GlobClip(_ImageListClip):
    """The images matched by a glob pattern such as ``/data/seq/*.png``, in natural name order.

    Only files with an image extension (.jpg .jpeg .png .bmp) count; ``**`` matches folders recursively.

    Args:
        pattern: the glob pattern.
        max_side: cap on the long side of the yielded frames; boxes follow.
        groundtruth: ground-truth file, or ``None`` (a glob has no folder to look one up in).

    Raises:
        ClipError: the pattern matches no image, the first frame does not decode, or the ground truth is
            malformed, has a line count other than the frame count, or a box off the frame.
    """

    def __init__(
        self, pattern: str, max_side: int | None = None, groundtruth: str | os.PathLike | None = None
    ) -> None:
        self.pattern = str(pattern)
        matches = (Path(match) for match in glob.glob(self.pattern, recursive=True))
        files = sorted((file for file in matches if is_image(file)), key=natural_sort_key)
        if not files:
            raise ClipError(f"the pattern {self.pattern!r} matches no images ({', '.join(IMAGE_EXTENSIONS)})")
        # The clip is named after the folder holding the frames; for an OTB "seq/img/*.jpg" that is "seq".
        folder = files[0].resolve().parent
        name = folder.parent.name if folder.name == "img" else folder.name
        super().__init__(name, files, max_side, None if groundtruth is None else Path(groundtruth))


class VideoClip(Clip):
    """A video file (mp4, avi, ...: whatever OpenCV's FFmpeg back end decodes).

    The frame count is found once, at construction, by grabbing every frame without converting it; the
    container's frame count is not trusted (it is an estimate for many files). Reading frames ``start ..
    stop - 1`` grabs its way to ``start`` rather than seeking, which is exact for every codec; the capture
    is kept open afterwards, so consecutive reads (as in :meth:`batches`) continue where the last one
    stopped instead of starting over.

    Args:
        path: the video file; its stem is the clip's name.
        max_side: cap on the long side of the yielded frames; boxes follow.
        groundtruth: ground-truth file (one line per frame), or ``None``.

    Attributes:
        fps: frames per second from the container, ``None`` when it does not say.

    Raises:
        ClipError: the file does not exist, does not open or yields no frame, or the ground truth is
            malformed, has a line count other than the frame count, or a box off the frame.
    """

    def __init__(
        self, path: str | os.PathLike, max_side: int | None = None, groundtruth: str | os.PathLike | None = None
    ) -> None:
        super().__init__(max_side)
        self.path = Path(path)
        self.name = self.path.stem
        if not self.path.is_file():
            raise ClipError(f"{self.path} does not exist" if not self.path.exists() else f"{self.path} is not a file")
        # A capture left open by the last _read and the index of the next frame it returns.
        self._parked: tuple[cv2.VideoCapture, int] | None = None

        capture = self._open()
        try:
            fps = capture.get(cv2.CAP_PROP_FPS)
            self.fps = float(fps) if fps and np.isfinite(fps) and fps > 0 else None
            ok, first = capture.read()
            if not ok or first is None:
                raise ClipError(f"{self.path}: video does not decode (no frame could be read)")
            self.native_size = first.shape[:2]
            num_frames = 1
            while capture.grab():
                num_frames += 1
        finally:
            capture.release()
        self._num_frames = num_frames
        self._native_groundtruth = (
            None if groundtruth is None else _load_groundtruth(Path(groundtruth), num_frames, self.native_size)
        )
        self.groundtruth_file = None if groundtruth is None else Path(groundtruth)

    def __len__(self) -> int:
        return self._num_frames

    def _open(self) -> cv2.VideoCapture:
        capture = cv2.VideoCapture(str(self.path))
        if not capture.isOpened():
            capture.release()
            raise ClipError(f"{self.path}: video does not decode (OpenCV cannot open it)")
        return capture

    def _take_capture(self, start: int) -> tuple[cv2.VideoCapture, int]:
        """A capture positioned at or before frame ``start``: the parked one if it can get there, else a new one."""
        parked, self._parked = self._parked, None
        if parked is not None:
            capture, position = parked
            if position <= start:
                return capture, position
            capture.release()
        return self._open(), 0

    def _park_capture(self, capture: cv2.VideoCapture, position: int) -> None:
        if self._parked is not None:  # another read finished first: keep only the most recent capture
            self._parked[0].release()
        self._parked = (capture, position)

    def _read(self, start: int, stop: int) -> Iterator[np.ndarray]:
        # Taking the capture out of self._parked while reading means two interleaved reads never share one.
        capture, position = self._take_capture(start)
        try:
            while position < start:
                if not capture.grab():
                    raise ClipError(f"{self.path}: frame {position + 1} does not decode (the video ended early)")
                position += 1
            held = None  # the last good frame of this read (on_bad_frame: hold)
            while position < stop:
                ok, bgr = capture.read()
                position += 1
                if not ok or bgr is None:
                    error = ClipError(f"{self.path}: frame {position} does not decode (the video ended early)")
                elif bgr.shape[:2] != self.native_size:
                    error = ClipError(
                        f"{self.path}: frame {position} is {bgr.shape[1]}x{bgr.shape[0]}, but the first frame "
                        f"is {self.native_size[1]}x{self.native_size[0]}"
                    )
                else:
                    held = cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)
                    yield held
                    continue
                frame = self._on_bad_frame(position - 1, error, held)
                if frame is not None:
                    yield frame
        except GeneratorExit:
            # The reader stopped early (e.g. Clip.frame): the position is still exact, keep the capture.
            self._park_capture(capture, position)
            raise
        except BaseException:
            capture.release()  # a capture in an unknown state is not worth keeping
            raise
        else:
            self._park_capture(capture, position)

    def close(self) -> None:
        """Release the capture kept open between reads (reading again reopens the file)."""
        if self._parked is not None:
            self._parked[0].release()
            self._parked = None

    def __del__(self) -> None:
        parked = getattr(self, "_parked", None)
        if parked is not None:
            try:
                parked[0].release()
            except Exception:  # at interpreter shutdown cv2 may already be torn down
                pass

    def __getstate__(self) -> dict:
        # An open capture cannot be pickled (e.g. into DataLoader workers); the copy opens its own.
        state = self.__dict__.copy()
        state["_parked"] = None
        return state


def _no_layout(folder: Path) -> str:
    """One line for a folder that is no sequence: what it holds instead (a dataset root), or what was looked for."""
    sequences = find_sequences(folder)
    if sequences:
        return (f"{folder} is a dataset root of {len(sequences)} sequences, not a clip: give one of them "
                f"(e.g. {sequences[0]}), or give the root to saltorch.evaluate --clips")
    return (f"no images in {folder} (nor in its img/ or color/; {', '.join(IMAGE_EXTENSIONS)}): it matches no clip "
            f"layout ({LAYOUT_SUMMARY})")


def open_clip(
    path: str | os.PathLike, max_side: int | None = None, groundtruth: str | os.PathLike | None = None
) -> Clip:
    """Open a clip, choosing the class from what ``path`` is.

    Args:
        path: a sequence folder of a tracking dataset (:class:`FolderClip`, its layout detected: OTB, GOT-10k,
            LaSOT, VOT, TrackingNet), a video file (:class:`VideoClip`, by extension:
            .mp4 .avi .mov .mkv .m4v .mpg .mpeg .wmv) or a glob pattern with ``*``, ``?`` or ``[``
            (:class:`GlobClip`). An existing file or folder wins over reading its name as a pattern.
        max_side: cap on the long side of the yielded frames; boxes and masks follow.
        groundtruth: ground-truth file overriding the one found in a folder; required for a box-annotated
            video or glob.

    Returns:
        The clip.

    Raises:
        ClipError: the path does not exist, is an empty folder, is a file of a type not accepted, or the
            clip itself cannot be read.
    """
    text = os.path.expanduser(os.fspath(path))
    candidate = Path(text)
    if candidate.is_dir():
        return FolderClip(candidate, max_side, groundtruth)
    if candidate.is_file():
        if candidate.suffix.lower() in VIDEO_EXTENSIONS:
            return VideoClip(candidate, max_side, groundtruth)
        raise ClipError(
            f"{candidate}: cannot open a {candidate.suffix or 'extension-less'} file as a clip; accepted are a folder "
            f"of images ({', '.join(IMAGE_EXTENSIONS)}; OTB img/ layout or images directly), a video "
            f"({', '.join(VIDEO_EXTENSIONS)}) or an image glob such as 'seq/*.jpg'"
        )
    if _GLOB_CHARACTERS.intersection(text):
        return GlobClip(text, max_side, groundtruth)
    raise ClipError(f"{candidate} does not exist")
