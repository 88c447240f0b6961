"""saltorch in the got10k toolkit (``pip install 'saltorch[got10k]'``): the toolkit's GOT-10k, OTB, UAV123, VOT,
LaSOT and DTB70 experiments run and score a saltorch config like any other tracker.

    from got10k.experiments import ExperimentGOT10k
    from saltorch.integrations.got10k import SaltorchTracker

    experiment = ExperimentGOT10k("data/GOT-10k", subset="val")
    experiment.run(SaltorchTracker("target_aware"))
    experiment.report(["target_aware"])

The toolkit calls ``init(image, box)`` on a sequence's first frame and ``update(image) -> box`` on every later
one, with PIL images at their native size. :class:`SaltorchTracker` makes of each image the frame
``python -m saltorch.run`` makes of the same file (long side capped at ``data.max_side``, the same resampling,
:func:`~saltorch.data.base.frame_tensor`), scales the start box as a clip's ground truth is scaled, and
returns boxes in the image's pixels, so its boxes are saltorch.run's on the same clip.

Pixel origin: the toolkit hands over a dataset's annotation as written. GOT-10k, OTB, UAV123 and LaSOT write
``x, y`` 1-based (saltorch's readers, :mod:`saltorch.data.datasets`, take them so), so by default the
adapter takes 1 from ``x, y`` on the way in and adds it back on the way out; ``one_based=False`` for a
dataset with 0-based boxes (VOT's). The toolkit's scores do not depend on the origin (both boxes share it);
the track does, by the pixel the start box covers.

The tracker is seeded (``seed`` of the config), so it tells the toolkit it is deterministic and the toolkit
runs each sequence once instead of three times.

The toolkit's OTB, UAV123, GOT-10k, LaSOT and DTB70 experiments hand a whole sequence to ``track(img_files,
box)``. For a config whose maps are computed on demand (target_aware) the adapter tracks it as
:meth:`~saltorch.tracking.tracker.SalientTracker.run` does, the images read ahead in a second thread beside the
tracking (and that thread its spare core, where the config's threads leave a core free): the boxes of the
toolkit's own loop of ``init`` and ``update``, faster. The time it reports for a frame is the wall time from
the previous frame's box to its own, so their sum is the sequence's (in the toolkit's loop PIL decodes each
image inside the timed call too).
"""

from __future__ import annotations

import time
from collections.abc import Iterator, Sequence
from pathlib import Path

import numpy as np
import torch
from PIL import Image

try:
    from got10k.trackers import Tracker
except ImportError as error:  # the toolkit 0.1.3 also imports six without declaring it
    raise ImportError(
        f"saltorch.integrations.got10k needs the got10k toolkit ({error}): pip install 'saltorch[got10k]'"
    ) from error

from saltorch.config import Config, load_config
from saltorch.data.base import Clip, frame_tensor, resized_size, to_native_pixels, to_working_pixels
from saltorch.evaluation.experiment import set_threads
from saltorch.tracking.tracker import SalientTracker

__all__ = ["SaltorchTracker"]


class SaltorchTracker(Tracker):
    """A saltorch config as a ``got10k.trackers.Tracker``.

    Args:
        config: a named config (``"target_aware"``, ``"default"``: :func:`~saltorch.config.named_configs`), the
            path of a config YAML, or a :class:`~saltorch.config.Config`.
        overrides: ``key.sub=value`` overrides, as on the command line (``["seed=1"]``).
        name: the tracker's name in the toolkit's results and reports (default: the config's name or file stem,
            ``saltorch`` for a ``Config``).
        one_based: the toolkit's boxes have 1-based ``x, y`` (GOT-10k, OTB, UAV123, LaSOT); ``False`` for
            0-based ones.

    Raises:
        ConfigError: an unknown config name, a file that does not load, or a bad override.

    Example:
        >>> tracker = SaltorchTracker("default", ["data.max_side=64"])
        >>> tracker.name, tracker.is_deterministic
        ('default', True)
    """

    def __init__(self, config: str | Path | Config = "target_aware", overrides: Sequence[str] = (),
                 name: str | None = None, one_based: bool = True) -> None:
        if isinstance(config, Config):
            if overrides:
                raise ValueError("overrides: give them with a config name or path, not with a Config")
            resolved, default_name = config, "saltorch"
        else:
            # the toolkit gives the start box: the track starts there, as saltorch.run's with tracker.init=groundtruth
            resolved = load_config(config, ["tracker.init=groundtruth", *overrides])
            default_name = Path(str(config)).stem
        super().__init__(name=name or default_name, is_deterministic=True)
        self.config = resolved
        self.one_based = one_based
        self.tracker = SalientTracker(resolved)
        self._size: tuple[int, int] | None = None  # the sequence's native (H, W), set by init
        self._frame_size = (0, 0)  # (H, W) of the frames the tracker takes
        self._scale = (1.0, 1.0)  # (sx, sy): frame size over native size

    def _frame(self, image) -> torch.Tensor:
        return frame_tensor(_rgb(image, self._size), self._frame_size)

    def _start(self, size: tuple[int, int], box) -> torch.Tensor:
        """A new sequence of images ``size`` ``(H, W)`` from ``box`` ``(x, y, w, h)`` in their pixels: the start
        box in the tracker's pixels, the seed and the threads set as ``saltorch.run`` sets them."""
        self._size = size
        self._frame_size = resized_size(*self._size, self.config.data.max_side)
        self._scale = (self._frame_size[1] / self._size[1], self._frame_size[0] / self._size[0])
        start = np.asarray(box, dtype=np.float64).reshape(4).copy()
        if self.one_based:
            start[:2] -= 1
        torch.manual_seed(self.config.seed)
        set_threads(self.config.threads)  # as saltorch.run: OpenCV's pool too
        return to_working_pixels(start, self._scale)

    def _native(self, boxes: torch.Tensor) -> np.ndarray:
        """Boxes ``(..., 4)`` in the tracker's pixels as the toolkit takes them: the images' pixels, float64."""
        native = to_native_pixels(boxes, self._scale).numpy().copy()
        if self.one_based:
            native[..., :2] += 1
        return native

    def init(self, image, box) -> None:
        """Start on ``image`` (a PIL image) from ``box`` ``(x, y, w, h)`` in its pixels.

        Raises:
            BadStartBox: a box no tracker can start from (:func:`~saltorch.tracking.protocol.check_start_box`).
        """
        start = self._start((image.height, image.width), box)
        self.tracker.init(self._frame(image), start)

    def update(self, image) -> np.ndarray:
        """The box ``(x, y, w, h)`` of the next image, in its pixels (float64)."""
        if self._size is None:
            raise RuntimeError("SaltorchTracker.update called before init")
        return self._native(self.tracker.step(self._frame(image)).box)

    def track(self, img_files: Sequence[str], box, visualize: bool = False) -> tuple[np.ndarray, np.ndarray]:
        """A whole sequence, as the toolkit's experiments call it: ``boxes`` ``(N, 4)`` (the first the given
        ``box``) and each frame's ``times`` in seconds ``(N,)`` (from the previous frame's box to its own; the
        first from the call). With maps computed on demand, the images are
        read ahead in a second thread (:meth:`~saltorch.tracking.tracker.SalientTracker.run`); otherwise, or
        with ``visualize``, the toolkit's own loop of :meth:`init` and :meth:`update`. The same boxes either
        way.

        Raises:
            BadStartBox: as :meth:`init`.
            ValueError: an image of another size than the first's.
        """
        if visualize or not self.tracker.maps_on_demand:
            return super().track(img_files, box, visualize)
        images = _SequenceImages(img_files, self.config.data.max_side)
        start = self._start(images.native_size, box)
        ended = [time.perf_counter()]  # when each frame's box came: a frame's time is the wait for it
        result = self.tracker.run(images, start, progress=lambda done: ended.append(time.perf_counter()))
        boxes = self._native(result.boxes)
        boxes[0] = box  # as the toolkit's loop: the given box, not its round trip
        return boxes, np.diff(np.asarray(ended, dtype=np.float64))


class _SequenceImages(Clip):
    """The toolkit's image files of a sequence as a clip, decoded as its own loop decodes them (PIL, in RGB)."""

    def __init__(self, files: Sequence[str], max_side: int | None) -> None:
        super().__init__(max_side)
        self.files = [str(file) for file in files]
        if not self.files:
            raise ValueError("img_files: got no image")
        folder = Path(self.files[0]).parent  # an OTB sequence's frames are in its img/ folder
        self.name = folder.parent.name if folder.name == "img" else folder.name
        with Image.open(self.files[0]) as first:
            self.native_size = (first.height, first.width)

    def __len__(self) -> int:
        return len(self.files)

    def _read(self, start: int, stop: int) -> Iterator[np.ndarray]:
        for file in self.files[start:stop]:
            with Image.open(file) as image:
                yield _rgb(image, self.native_size, file)


def _rgb(image, size: tuple[int, int], file: str | None = None) -> np.ndarray:
    """A PIL image as an ``(H, W, 3)`` uint8 RGB array of the sequence's ``size`` ``(H, W)``."""
    rgb = np.asarray(image if image.mode == "RGB" else image.convert("RGB"))
    if rgb.shape[:2] != size:
        where = f"{file}: " if file is not None else ""
        raise ValueError(f"{where}image: expected {size[1]}x{size[0]} as the sequence's first image, "
                         f"got {rgb.shape[1]}x{rgb.shape[0]}")
    return rgb
