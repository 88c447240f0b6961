# Ablation of configs/target_aware.yaml: the particles weighed with eq. 14's displacement term (beta1, the box's
# move relative to its size) at the paper's gain, 5, as configs/default.yaml; target_aware leaves it out (the
# walk that draws the particles about the last box is the filter's motion prior already).
base: ../target_aware.yaml
likelihood:
  displacement_gain: 5.0
