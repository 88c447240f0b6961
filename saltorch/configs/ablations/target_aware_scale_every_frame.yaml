# Variant of configs/target_aware.yaml: the size searched on every followed frame, the ones the template doubts
# too (LMCF gates only the models' updates), not on the confident frames alone.
base: ../target_aware.yaml
template:
  scale_frames: every
