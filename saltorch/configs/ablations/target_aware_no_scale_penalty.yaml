# Ablation of configs/target_aware.yaml: the scale search's plain argmax over its 5 windows (SAMF), without
# SiamFC's penalty on the sizes other than the current one.
base: ../target_aware.yaml
template:
  scale_penalty: 1.0
