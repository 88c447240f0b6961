# configs/learned_saliency.yaml with the learned map alone as the static map: DUTSSaliencyUNet replaces the
# hand-made static maps (contrast, center-surround, distribution are not computed). Everything else is the
# paper's: the motion maps on frames that move, the saliency-ratio fusion, the particle score, the attention.
fusion:
  features: []
  weights: []
  learned:
    module: saltorch.saliency.models:DUTSSaliencyUNet
    checkpoint: null
    weight: 1.0
    name: learned
