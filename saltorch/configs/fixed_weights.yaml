# Ablation: the fixed 0.3 / 0.45 / 0.25 fusion weights on every frame instead of the saliency ratios (eq. 11).
fusion:
  weighting: fixed
