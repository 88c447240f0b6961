# The static fusion weights (local contrast / regional center-surround / global distribution): the paper's
# 0.3 / 0.45 / 0.25 and its six neighbours on the simplex, 0.15 moved from one weight to another (7 points).
# The weights are fixed on every frame (fixed_weights.yaml) and only the static set is used, so the swept
# weights are the ones that make each fused map (with saliency-ratio weights they would only be a fallback).
#   python -m saltorch.sweep configs/sweeps/fusion_weights.yaml --clips ../shared/data/tracking \
#       --out results/sweep_fusion_weights --max-frames 60 --workers 2
base: ../fixed_weights.yaml        # relative to this file's folder
overrides:
  - fusion.selection=static
mode: grid
parameters:
  fusion.weights: {simplex: 3, step: 0.15, around: [0.3, 0.45, 0.25], radius: 1}
