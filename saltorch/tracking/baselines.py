"""Comparison trackers behind the tracker's interface: OpenCV's CSRT, KCF and MIL, and the classic mean-shift
and CamShift on a hue back-projection (Comaniciu et al. 2003, the paper's Fig. 5 comparison).

Each follows :class:`saltorch.tracking.protocol.Tracker`: ``init(frame, box) -> TrackStep`` then
``step(frame) -> TrackStep`` on ``(3, H, W)`` RGB frames in [0, 1] with ``(x, y, w, h)`` 0-based boxes, and
``run(clip, init_box)`` (:func:`saltorch.tracking.protocol.track_clip`) for a whole clip. None finds the object
itself: ``init`` without a box raises :class:`~saltorch.tracking.protocol.StartBoxRequired`. When a tracker reports a
failure it keeps its last box (the OTB toolkits' convention for trackers without a "lost" state), so every
frame has a box; that step's phase is ``lost`` and its score 0 (else ``tracking``, 1).

Each states ``min_box_side``, the shortest side (px, in the frames it is given) of a start box it can follow;
:mod:`saltorch.evaluate` skips a job whose start box is smaller, with that reason. OpenCV's MIL never returns
from its first ``update`` on a box of 4 px a side or less (measured on Crossing at 320 px: 5 px runs), so its
minimum is 8 px, with a margin; KCF and CSRT ran on a 2 px box, mean-shift and CamShift on 1 px.
"""

from __future__ import annotations

from collections.abc import Callable

import cv2
import numpy as np
import torch

from saltorch.errors import ConfigError
from saltorch.tracking.protocol import StartBoxRequired, StepLoop, TrackStep

__all__ = ["BASELINES", "HueMeanShift", "OpenCVTracker", "make_baseline"]


def _bgr(frame: torch.Tensor) -> np.ndarray:
    """``(3, H, W)`` float RGB in [0, 1] -> ``(H, W, 3)`` uint8 BGR, as OpenCV wants.

    Converted in numpy, one thread: torch spread this small conversion over its intra-op threads, and at 2
    threads on 2 busy cores it cost KCF more than half its frame rate (28 against 67 fps on David).
    """
    chw = frame.detach().cpu().numpy()
    # the same float32 steps as torch's clamp, * 255 and round (half to even), so the same bytes
    rgb = np.rint(np.clip(chw, 0, 1) * np.float32(255)).astype(np.uint8)
    return np.ascontiguousarray(rgb.transpose(1, 2, 0)[..., ::-1])


def _int_box(box: torch.Tensor, frame_size: tuple[int, int]) -> tuple[int, int, int, int]:
    """A float box as OpenCV's integer rectangle, inside the frame and at least 1 px."""
    height, width = frame_size
    x, y, w, h = (float(v) for v in box)
    left, top = int(np.clip(round(x), 0, width - 1)), int(np.clip(round(y), 0, height - 1))
    right, bottom = int(np.clip(round(x + w), left + 1, width)), int(np.clip(round(y + h), top + 1, height))
    return left, top, right - left, bottom - top


def _start_box(tracker: object, box: torch.Tensor | None) -> torch.Tensor:
    if box is None:
        raise StartBoxRequired(f"{type(tracker).__name__} cannot find the object itself: init needs a start box")
    return torch.as_tensor(box, dtype=torch.float32)


def _step(box: torch.Tensor, found: bool = True) -> TrackStep:
    """One frame's :class:`TrackStep` of a one-object tracker that reports found or not (no score of its own)."""
    return TrackStep(box, 1.0 if found else 0.0, "tracking" if found else "lost")


class OpenCVTracker(StepLoop):
    """One of OpenCV's learned-appearance trackers (``cv2.TrackerCSRT_create`` and the like)."""

    def __init__(self, create: Callable[[], object], min_box_side: float = 2.0) -> None:
        self._create = create
        self.min_box_side = min_box_side
        self._tracker = None
        self._box: torch.Tensor | None = None

    def init(self, frame: torch.Tensor, box: torch.Tensor | None = None) -> TrackStep:
        box = _start_box(self, box)
        image = _bgr(frame)
        self._tracker = self._create()
        self._tracker.init(image, _int_box(box, image.shape[:2]))
        self._box = box.clone()
        return _step(self._box)

    def step(self, frame: torch.Tensor) -> TrackStep:
        if self._tracker is None:
            raise RuntimeError("step called before init")
        ok, found = self._tracker.update(_bgr(frame))
        if ok:
            self._box = torch.tensor(found, dtype=torch.float32)
        return _step(self._box, bool(ok))


class HueMeanShift(StepLoop):
    """Mean-shift (``camshift=False``) or CamShift on the back-projection of the first box's hue histogram.

    Pixels too dark or too grey for a reliable hue (value < 32 or saturation < 60 of 255, as in OpenCV's
    CamShift sample) are left out of the histogram.
    """

    def __init__(self, camshift: bool = False, bins: int = 16, iterations: int = 10, epsilon: float = 1.0) -> None:
        self.camshift, self.bins = camshift, bins
        self.min_box_side = 1.0
        self.criteria = (cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_COUNT, iterations, epsilon)
        self._histogram: np.ndarray | None = None
        self._window: tuple[int, int, int, int] | None = None

    def init(self, frame: torch.Tensor, box: torch.Tensor | None = None) -> TrackStep:
        box = _start_box(self, box)
        hsv = cv2.cvtColor(_bgr(frame), cv2.COLOR_BGR2HSV)
        self._window = _int_box(box, hsv.shape[:2])
        x, y, w, h = self._window
        region = hsv[y : y + h, x : x + w]
        valid = cv2.inRange(region, (0, 60, 32), (180, 255, 255))
        histogram = cv2.calcHist([region], [0], valid, [self.bins], [0, 180])
        self._histogram = cv2.normalize(histogram, None, 0, 255, cv2.NORM_MINMAX)
        return _step(torch.tensor(self._window, dtype=torch.float32))

    def step(self, frame: torch.Tensor) -> TrackStep:
        if self._histogram is None:
            raise RuntimeError("step called before init")
        hsv = cv2.cvtColor(_bgr(frame), cv2.COLOR_BGR2HSV)
        projection = cv2.calcBackProject([hsv], [0], self._histogram, [0, 180], 1)
        projection &= cv2.inRange(hsv, (0, 60, 32), (180, 255, 255))
        found = True
        if self.camshift:
            _, window = cv2.CamShift(projection, self._window, self.criteria)
            found = window[2] > 0 and window[3] > 0  # CamShift collapses to an empty window on an empty projection
            if found:
                self._window = tuple(int(v) for v in window)
        else:
            _, window = cv2.meanShift(projection, self._window, self.criteria)
            self._window = tuple(int(v) for v in window)
        return _step(torch.tensor(self._window, dtype=torch.float32), found)


BASELINES: dict[str, Callable[[], StepLoop]] = {
    "csrt": lambda: OpenCVTracker(cv2.TrackerCSRT_create, min_box_side=2.0),
    "kcf": lambda: OpenCVTracker(cv2.TrackerKCF_create, min_box_side=2.0),
    "mil": lambda: OpenCVTracker(cv2.TrackerMIL_create, min_box_side=8.0),  # hangs at 4 px (module docstring)
    "meanshift": lambda: HueMeanShift(camshift=False),
    "camshift": lambda: HueMeanShift(camshift=True),
}
"""Comparison tracker name -> a factory of a fresh one (no arguments: none reads saltorch's config).

>>> {name: make_baseline(name).min_box_side for name in BASELINES}
{'csrt': 2.0, 'kcf': 2.0, 'mil': 8.0, 'meanshift': 1.0, 'camshift': 1.0}
"""


def make_baseline(name: str) -> StepLoop:
    """A fresh comparison tracker by name (a key of :data:`BASELINES`)."""
    if name not in BASELINES:
        raise ConfigError(f"baseline: got {name!r}, allowed: {', '.join(BASELINES)}")
    return BASELINES[name]()
