# Ablation of configs/target_aware.yaml: the lost target's search also tries the window of the box its filter
# follows, so that a place elsewhere re-acquires the target only where the template answers it above that box
# (the box followed stays on the target on half the frames searched: docs/target_aware.md).
base: ../target_aware.yaml
attention:
  search_followed: true
