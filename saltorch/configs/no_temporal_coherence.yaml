# Ablation: particles weighed without the temporal cost (eq. 14): neither the box's move nor the colour chi2.
likelihood:
  displacement_gain: 0.0
  histogram_gain: 0.0
