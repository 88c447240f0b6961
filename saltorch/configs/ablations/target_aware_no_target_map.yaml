# Ablation of configs/target_aware.yaml: the paper's bottom-up F instead of the target's colour map.
base: ../target_aware.yaml
fusion:
  target:
    mix: 0.0
