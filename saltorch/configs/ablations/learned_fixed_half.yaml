# configs/learned_saliency.yaml with fixed fusion weights (no saliency ratio): the learned map has half of
# the weight (1.0 against the paper's 0.3 / 0.45 / 0.25). A candidate of the cross-validated choice of fusion
# weights in docs/learning.md.
base: ../learned_saliency.yaml
fusion:
  weighting: fixed
  learned: {weight: 1.0}
