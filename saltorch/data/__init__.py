"""Clips: sequence folders of the common tracking datasets (OTB, GOT-10k, LaSOT, VOT, TrackingNet, detected),
video files, image globs and the built-in synthetic scenarios."""

from saltorch.data.base import Clip
from saltorch.data.clips import FolderClip, GlobClip, VideoClip, open_clip
from saltorch.data.datasets import LAYOUTS, detect_layout, find_sequences
from saltorch.data.groundtruth import read_groundtruth, write_groundtruth
from saltorch.data.synthetic import SCENARIOS, SyntheticClip

__all__ = [
    "LAYOUTS",
    "SCENARIOS",
    "Clip",
    "FolderClip",
    "GlobClip",
    "SyntheticClip",
    "VideoClip",
    "detect_layout",
    "find_sequences",
    "load_clip",
    "open_clip",
    "read_groundtruth",
    "write_groundtruth",
]


def load_clip(data, seed: int = 0) -> Clip:
    """The clip a :class:`~saltorch.config.DataConfig` names: ``data.path`` opened by :func:`open_clip`, or
    the built-in synthetic clip (``data.synthetic``, rendered from ``seed``) when the path is empty; cut to
    ``data.max_frames`` frames; ``data.on_bad_frame`` says what a frame that does not decode does."""
    if not data.path:
        synthetic = data.synthetic
        clip: Clip = SyntheticClip(
            synthetic.scenario,
            seed=seed,
            frames=synthetic.frames,
            size=(synthetic.height, synthetic.width),
            max_side=data.max_side,
        )
    else:
        clip = open_clip(data.path, max_side=data.max_side, groundtruth=data.groundtruth or None)
    clip.on_bad_frame = getattr(data, "on_bad_frame", "stop")
    if data.max_frames is not None and data.max_frames < len(clip):
        clip = clip.slice(0, data.max_frames)
    return clip
