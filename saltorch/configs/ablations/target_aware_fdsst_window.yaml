# Variant of configs/target_aware.yaml: the template's window grown by 2 times the box's mean side instead of
# Staple's 1 (fDSST's padding, Danelljan et al. 2017: a window 3x a square target's side). Not adopted
# (docs/target_aware.md).
base: ../target_aware.yaml
template:
  padding: 2.0
