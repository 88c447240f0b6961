# Ablation of configs/target_aware.yaml: the config before its size became the scale search's alone and its
# re-detection gated (issue 24, at cc4c758): the particles walk in size, the size is searched on confident frames
# alone (by the windows' plain argmax, no scale penalty), a lost target is found again anywhere, and frames
# are shrunk to a long side of 320.
base: ../target_aware.yaml
data:
  max_side: 320
tracker:
  motion_noise: [0.25, 0.25, 0.005, 0.005]
template:
  scale_frames: confident
  scale_penalty: 1.0
attention:
  reacquire_gate: 0.0
