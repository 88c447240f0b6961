# Ablation: the motion feature set on every frame after the first (frame 1 has no motion and is detected on
# the static maps). Keys not set here keep the defaults (configs/default.yaml).
fusion:
  selection: motion
