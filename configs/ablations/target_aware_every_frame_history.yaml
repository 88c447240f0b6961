# Variant of configs/target_aware.yaml: LMCF's means over every tracked frame instead of the confident ones,
# so that a target whose frozen models answer it ever less (an appearance that drifts) is trusted, and learnt
# from, again (with the confident frames alone, Car4 was lost on frame 12 and never re-acquired).
base: ../target_aware.yaml
template:
  history: every
