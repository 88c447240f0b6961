"""saltorch: the salient-object tracker of Zhang et al. (ACCV 2009) as a batched PyTorch framework."""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING

__version__ = "0.1.0"

# The entry points a researcher needs, each from the module that owns it. They are loaded on first use
# (module ``__getattr__``, PEP 562), so ``import saltorch`` stays cheap and does not import torch; ``dir()``
# and ``from saltorch import *`` list and load them all.
_EXPORTS = {
    "saltorch.config": ("Config", "load_config"),
    "saltorch.data": ("SyntheticClip", "load_clip", "open_clip"),
    "saltorch.saliency.fusion": ("MotionSaliency", "StaticSaliency"),
    "saltorch.tracking.likelihood": ("BoxScorer",),
    "saltorch.tracking.filter": ("ParticleFilter",),
    "saltorch.tracking.tracker": ("SalientTracker",),
    "saltorch.tracking.learning": ("LearnableTracker",),
    "saltorch.tracking.protocol": ("TrackResult", "TrackStep"),
    "saltorch.boxes": ("center_error", "iou"),
    "saltorch.evaluation.metrics": ("precision_at", "precision_curve", "success_auc", "success_curve"),
}
_MODULE_OF = {name: module for module, names in _EXPORTS.items() for name in names}

__all__ = ["__version__", *sorted(_MODULE_OF)]

if TYPE_CHECKING:
    from saltorch.boxes import center_error, iou
    from saltorch.config import Config, load_config
    from saltorch.data import SyntheticClip, load_clip, open_clip
    from saltorch.evaluation.metrics import precision_at, precision_curve, success_auc, success_curve
    from saltorch.saliency.fusion import MotionSaliency, StaticSaliency
    from saltorch.tracking.filter import ParticleFilter
    from saltorch.tracking.learning import LearnableTracker
    from saltorch.tracking.likelihood import BoxScorer
    from saltorch.tracking.protocol import TrackResult, TrackStep
    from saltorch.tracking.tracker import SalientTracker


def __getattr__(name: str):
    module = _MODULE_OF.get(name)
    if module is None:
        raise AttributeError(f"module 'saltorch' has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value  # later look-ups skip this function
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))
