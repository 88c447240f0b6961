# Ablation of configs/target_aware.yaml: no scale step (the box keeps its first size, up to the walk's 0.5 %).
base: ../target_aware.yaml
template:
  scales: 1
