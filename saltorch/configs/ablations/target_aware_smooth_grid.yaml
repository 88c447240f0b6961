# Variant of configs/target_aware.yaml: the template's cell grid with sides 2^a 3^b 5^c (FFT-fast, as OpenCV's
# trackers pick getOptimalDFTSize), not Staple's nearest integer (38x37 on a square box: a prime side).
base: ../target_aware.yaml
template:
  smooth_grid: true
