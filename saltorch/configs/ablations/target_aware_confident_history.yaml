# Ablation of configs/target_aware.yaml: LMCF's means over the confident frames alone (the target-aware config
# before the every-frame history; its row "target_aware" in docs/target_aware.md's run). A target whose frozen
# models answer it ever less is then never trusted again (Car4: lost on frame 12, never re-acquired).
base: ../target_aware.yaml
template:
  history: confident
