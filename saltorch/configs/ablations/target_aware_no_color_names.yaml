# Ablation of configs/target_aware.yaml: the correlation filter on Staple's fHOG and grey level alone, without
# the cells' Colour Names (the target-aware config before they were added).
base: ../target_aware.yaml
template:
  features: fhog
