# Ablation: the static feature set on every frame (no motion field). Keys not set here keep the defaults
# (configs/default.yaml, the paper's full method).
fusion:
  selection: static
