"""saltorch: the salient-object tracker of Zhang et al. (ACCV 2009) as a batched PyTorch framework."""

__version__ = "0.1.0"
