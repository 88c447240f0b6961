# Variant of configs/target_aware.yaml: the template's window grown by 1.5 times the box's mean side instead of
# Staple's 1 (KCF's padding, Henriques et al. 2015: a window 2.5x a square target's side), so that a target
# that moves fast for its size stays inside the window it is searched in. Not adopted (docs/target_aware.md).
base: ../target_aware.yaml
template:
  padding: 1.5
