# Variant of configs/target_aware.yaml (issue 12, item 1): a lost target is also looked for at the box the CRF
# of the detection section (PAPER.md section 6, the min-cut) finds with the target's colour map as its one
# unary (its most salient component), besides the strongest windows of that map and where it was lost; its
# template decides, as for the other candidates.
base: ../target_aware.yaml
attention:
  redetect: crf
