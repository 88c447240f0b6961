# The paper's tracker (configs/default.yaml) with DUTSSaliencyUNet, the shipped DUTS-TR network
# (docs/learning.md), as a fourth static map beside contrast, center-surround and distribution: the
# saliency-ratio fusion (eqs. 10, 11) weighs all four each frame; 0.25 is its fixed weight where the ratios
# cannot be read (the four 0.3 / 0.45 / 0.25 / 0.25 are renormalised to sum 1).
fusion:
  learned:
    module: saltorch.saliency.models:DUTSSaliencyUNet
    checkpoint: null
    weight: 0.25
    name: learned
