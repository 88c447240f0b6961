"""The registry of trackers: the names that ``--trackers`` takes, and a user's tracker as ``pkg.module:Class``.

:data:`TRACKERS` maps a name to a factory. A factory (or a user's class) whose first parameter is named
``config`` is built as ``factory(config)`` with the resolved saltorch :class:`~saltorch.config.Config`;
any other is built with no arguments (the comparison trackers: they read no saltorch setting, so only the
config's ``data.max_side``, the working size of the frames, bears on their track). What is built follows
:class:`saltorch.tracking.protocol.Tracker`; a class without a ``run`` of its own is run by
:func:`saltorch.tracking.protocol.track_clip`.

Adding a tracker to the evaluation is one entry here (or, from outside saltorch, a class named on the
command line: ``--trackers saltorch,mypkg.trackers:HoldStill``).

>>> sorted(TRACKERS)
['camshift', 'csrt', 'kcf', 'learnable', 'meanshift', 'mil', 'saltorch']
>>> takes_config(TRACKERS["saltorch"]), takes_config(TRACKERS["kcf"])
(True, False)
"""

from __future__ import annotations

import importlib
import inspect
from collections.abc import Callable

import torch

from saltorch.config import Config
from saltorch.errors import SaltorchError
from saltorch.tracking.baselines import BASELINES
from saltorch.tracking.learning import LearnableTracker
from saltorch.tracking.protocol import Tracker, TrackResult, track_clip
from saltorch.tracking.tracker import SalientTracker

__all__ = ["SALTORCH", "TRACKERS", "build_tracker", "is_user_tracker", "load_user_tracker", "run_tracker",
           "takes_config", "tracker_factory"]

SALTORCH = "saltorch"

TRACKERS: dict[str, Callable[..., Tracker]] = {SALTORCH: SalientTracker, "learnable": LearnableTracker, **BASELINES}
"""Tracker name -> factory: ``saltorch`` (:class:`~saltorch.tracking.tracker.SalientTracker`) and ``learnable`` (its
differentiable twin :class:`~saltorch.tracking.learning.LearnableTracker`, with the config's values before any
fitting; it needs a start box), both built from the config, and the comparison trackers of
:data:`saltorch.tracking.baselines.BASELINES` (built with no arguments)."""

PROTOCOL_METHODS = ("init", "step")


def takes_config(factory: Callable) -> bool:
    """Whether ``factory`` is built with the config: its first parameter is named ``config``."""
    try:
        parameters = list(inspect.signature(factory).parameters)
    except (TypeError, ValueError):  # a builtin without a signature
        return False
    return bool(parameters) and parameters[0] == "config"


def is_user_tracker(name: str) -> bool:
    """Whether a ``--trackers`` item names a user's class (``pkg.module:Class``) rather than a registry name."""
    return ":" in name


def load_user_tracker(reference: str, option: str = "--trackers") -> type:
    """The class ``pkg.module:Class`` names, checked to have the protocol's ``init`` and ``step``.

    Raises:
        SaltorchError: one line naming ``option`` and what is wrong: the module does not import, it has no
            such attribute, the attribute is not a class, or the class lacks ``init`` or ``step``.
    """
    module_name, _, attribute = reference.partition(":")
    if not module_name or not attribute:
        raise SaltorchError(f"{option}: {reference!r}: a user's tracker is named pkg.module:Class")
    try:
        module = importlib.import_module(module_name)
    except ImportError as error:
        raise SaltorchError(f"{option}: {reference}: cannot import {module_name} ({error})") from None
    target = module
    for part in attribute.split("."):
        if not hasattr(target, part):
            raise SaltorchError(f"{option}: {reference}: {module_name} has no attribute {attribute}")
        target = getattr(target, part)
    if not inspect.isclass(target):
        raise SaltorchError(f"{option}: {reference}: is a {type(target).__name__}, not a tracker class")
    missing = [name for name in PROTOCOL_METHODS if not callable(getattr(target, name, None))]
    if missing:
        raise SaltorchError(f"{option}: {reference}: has no {' or '.join(missing)} method (a tracker has "
                            "init(frame, box=None) and step(frame), see saltorch.tracking.protocol.Tracker)")
    return target


def tracker_factory(name: str, option: str = "--trackers") -> Callable[..., Tracker]:
    """The factory a tracker name stands for: a key of :data:`TRACKERS` or a user's ``pkg.module:Class``.

    Raises:
        SaltorchError: an unknown name (the message lists the registry's names) or a bad user class.
    """
    if is_user_tracker(name):
        return load_user_tracker(name, option)
    if name not in TRACKERS:
        raise SaltorchError(f"{option}: unknown tracker {name!r}, allowed: {', '.join(TRACKERS)} "
                            "or a class as pkg.module:Class")
    return TRACKERS[name]


def build_tracker(name: str, config: Config) -> Tracker:
    """A fresh tracker by name (see :func:`tracker_factory`), given ``config`` when its factory takes one."""
    factory = tracker_factory(name)
    return factory(config) if takes_config(factory) else factory()


def run_tracker(tracker: Tracker, clip, init_box: torch.Tensor | None = None,
                progress: Callable[[int], None] | None = None) -> TrackResult:
    """Track a whole clip: the tracker's own ``run`` when it has one, else
    :func:`~saltorch.tracking.protocol.track_clip`."""
    run = getattr(tracker, "run", None)
    if callable(run):
        return run(clip, init_box, progress)
    return track_clip(tracker, clip, init_box, progress)
