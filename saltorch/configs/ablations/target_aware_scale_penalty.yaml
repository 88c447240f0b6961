# Variant of configs/target_aware.yaml: SiamFC's scale penalty (Bertinetto et al. 2016), the peaks of the windows
# other than the current size counted 0.9745 times theirs, so that a size changes only where a window answers
# clearly better.
base: ../target_aware.yaml
template:
  scale_penalty: 0.9745
