"""Tracking (section 5 of the paper and what goes beyond it): boxes over time, read off the saliency maps.

- :mod:`~saltorch.tracking.likelihood`: the particle score (saliency inside, edges along the border,
  consistency with the last box, and the target-aware terms), one score for both trackers;
- :mod:`~saltorch.tracking.filter`: the particle filter (predict, update, resample, estimate), which knows
  nothing of saliency;
- :mod:`~saltorch.tracking.target` and :mod:`~saltorch.tracking.template`: the target's colour model and its
  correlation filter;
- :mod:`~saltorch.tracking.attention`: per-object attention (establish, follow, shift, re-detect);
- :mod:`~saltorch.tracking.tracker`: :class:`~saltorch.tracking.tracker.SalientTracker`, which wires the maps,
  the score and the filter; :mod:`~saltorch.tracking.learning`: its differentiable twin;
- :mod:`~saltorch.tracking.protocol`: the tracker protocol every tracker follows;
  :mod:`~saltorch.tracking.baselines`: OpenCV's trackers behind it; :mod:`~saltorch.tracking.registry`: the
  names ``--trackers`` takes.
"""

__all__: list[str] = []
