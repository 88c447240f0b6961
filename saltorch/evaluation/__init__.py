"""Evaluation: trackers and maps scored against annotations, and the experiments built on the scores.

- :mod:`~saltorch.evaluation.metrics`: the OTB scores (success, precision) and the saliency map scores;
- :mod:`~saltorch.evaluation.jobs`, :mod:`~saltorch.evaluation.runner`, :mod:`~saltorch.evaluation.results`:
  one evaluation (``python -m saltorch.evaluate``): its jobs, how they run, its tables and plots;
- :mod:`~saltorch.evaluation.sweep`: config sweeps (``python -m saltorch.sweep``);
- :mod:`~saltorch.evaluation.crossval`: cross-validation over clips of fitted settings;
- :mod:`~saltorch.evaluation.saliency`: the saliency benchmark (``python -m saltorch.saliency_eval``);
- :mod:`~saltorch.evaluation.experiment` and :mod:`~saltorch.evaluation.viz`: what the command lines and the
  experiment scripts share (arguments, exit codes, figures).
"""

__all__: list[str] = []
