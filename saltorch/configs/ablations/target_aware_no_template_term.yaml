# Ablation of configs/target_aware.yaml: the template's response left out of the particle score (its scale
# search and confidence stay).
base: ../target_aware.yaml
likelihood:
  template_gain: 0.0
