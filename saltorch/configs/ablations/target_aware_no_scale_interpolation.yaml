# Ablation of configs/target_aware.yaml: the size of the scale search's best window, in whole 2 % steps
# (template.scale_interpolation: none), instead of the vertex of the parabola through its penalised peak and its
# neighbours'.
base: ../target_aware.yaml
template:
  scale_interpolation: none
