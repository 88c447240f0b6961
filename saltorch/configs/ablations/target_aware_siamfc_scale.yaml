# Variant of configs/target_aware.yaml: SiamFC's scale step (Bertinetto et al. 2016) whole, its penalty of 0.9745
# on the windows other than the current size (target_aware's) and its damping: the size moves 0.59 of the way
# to the best window's.
base: ../target_aware.yaml
template:
  scale_penalty: 0.9745
  scale_damping: 0.59
