# Ablation of configs/target_aware.yaml: without eq. 14's colour term (its beta2, likelihood.histogram_gain, 0):
# the particles are weighed without the chi2 between their colour histograms and the running reference, which
# the target's own colour model might make redundant, and the colour integral histogram, the costliest table of
# a 640x360 frame (docs/speed.md), is not built.
base: ../target_aware.yaml
likelihood:
  histogram_gain: 0.0
