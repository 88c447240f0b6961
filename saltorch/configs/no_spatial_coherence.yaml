# Ablation: particles weighed without the edge band along the box border (eq. 13).
likelihood:
  spatial_gain: 0.0
