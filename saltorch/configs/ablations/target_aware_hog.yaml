# Ablation of configs/target_aware.yaml: the template's cells described by HOG-like features, 9 unsigned
# orientations (block-normalised as Dalal and Triggs) and the grey level, instead of Staple's fHOG and the Colour Names (the
# target-aware config before fHOG was added).
base: ../target_aware.yaml
template:
  features: hog
