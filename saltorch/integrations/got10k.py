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
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np
import torch

try:
    from got10k.trackers import Tracker
except ImportError as error:  # the toolkit 0.1.3 also imports six without declaring it
    raise ImportError(
        f"saltorch.integrations.got10k needs the got10k toolkit ({error}): pip install 'saltorch[got10k]'"
    ) from error

from saltorch.config import Config, load_config
from saltorch.data.base import frame_tensor, resized_size, to_native_pixels, to_working_pixels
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
        rgb = np.asarray(image if image.mode == "RGB" else image.convert("RGB"))
        if rgb.shape[:2] != self._size:
            raise ValueError(f"image: expected {self._size[1]}x{self._size[0]} as the sequence's first image, "
                             f"got {rgb.shape[1]}x{rgb.shape[0]}")
        return frame_tensor(rgb, self._frame_size)

    def init(self, image, box) -> None:
        """Start on ``image`` (a PIL image) from ``box`` ``(x, y, w, h)`` in its pixels.

        Raises:
            BadStartBox: a box no tracker can start from (:func:`~saltorch.tracking.protocol.check_start_box`).
        """
        self._size = (image.height, image.width)
        self._frame_size = resized_size(*self._size, self.config.data.max_side)
        self._scale = (self._frame_size[1] / self._size[1], self._frame_size[0] / self._size[0])
        start = np.asarray(box, dtype=np.float64).reshape(4).copy()
        if self.one_based:
            start[:2] -= 1
        torch.manual_seed(self.config.seed)
        set_threads(self.config.threads)  # as saltorch.run: OpenCV's pool too
        self.tracker.init(self._frame(image), to_working_pixels(start, self._scale))

    def update(self, image) -> np.ndarray:
        """The box ``(x, y, w, h)`` of the next image, in its pixels (float64)."""
        if self._size is None:
            raise RuntimeError("SaltorchTracker.update called before init")
        step = self.tracker.step(self._frame(image))
        box = to_native_pixels(step.box, self._scale).numpy().copy()
        if self.one_based:
            box[:2] += 1
        return box
