# Variant of configs/target_aware.yaml: the template's cells described by Staple's features (Bertinetto et al.
# 2016: Felzenszwalb's HOG, 18 contrast-sensitive and 9 -insensitive orientations each normalised by the four
# blocks around the cell, and the grey level: 28 channels) instead of 9 unsigned orientations and the grey level.
base: ../target_aware.yaml
template:
  features: fhog
