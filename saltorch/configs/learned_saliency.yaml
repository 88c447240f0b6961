# The paper's tracker (configs/default.yaml) on a learned static saliency map: DUTSSaliencyUNet, the network
# shipped in the package (trained from scratch on DUTS-TR, docs/learning.md), is the only static map; the
# hand-made static maps (contrast, center-surround, distribution) are not computed. Everything else is the
# paper's: the motion maps on frames that move, the saliency-ratio fusion, the particle score, the attention.
# The 21-clip run against the paper's default is in docs/learning.md.
fusion:
  features: []
  weights: []
  learned:
    module: saltorch.saliency.models:DUTSSaliencyUNet
    checkpoint: null
    weight: 1.0
    name: learned
