# The paper's tracker (configs/default.yaml) with a learned saliency map: DUTSSaliencyUNet, the network shipped in
# the package (trained from scratch on DUTS-TR, docs/learning.md), as a fourth static map beside contrast,
# center-surround and distribution. The saliency-ratio fusion (eqs. 10, 11) weighs all four each frame; 0.25 is
# the learned map's fixed weight where the ratios cannot be read (the four 0.3 / 0.45 / 0.25 / 0.25 are
# renormalised to sum 1). The network alone as the static map is ablations/learned_alone.yaml; which of these
# (and of fixed weights) to ship was chosen on the 21 dev clips, and the cross-validated figure of that choice
# is in docs/learning.md.
fusion:
  learned:
    module: saltorch.saliency.models:DUTSSaliencyUNet
    checkpoint: null
    weight: 0.25
    name: learned
