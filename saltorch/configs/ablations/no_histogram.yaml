# Ablation: particles weighed without the colour-histogram part of the temporal cost (eq. 14, beta2): the
# box's move from the last box stays. Keys not set here keep the defaults (configs/default.yaml).
likelihood:
  histogram_gain: 0.0
