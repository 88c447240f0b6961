# Ablation: particles weighed without the displacement part of the temporal cost (eq. 14, beta1): the colour
# chi2 against the last box stays. Keys not set here keep the defaults (configs/default.yaml).
likelihood:
  displacement_gain: 0.0
