# Ablation of configs/target_aware.yaml: the config before its size became the scale search's alone and its
# re-detection gated (issue 24, at cc4c758): the particles walk in size, the size is searched on confident frames
# alone (by the windows' plain argmax, no scale penalty, in whole steps), a lost target is found again anywhere,
# frames are shrunk to a long side of 320, eq. 14's displacement term is counted (the paper's gain, 5), and
# LMCF's means are over the whole clip.
base: ../target_aware.yaml
data:
  max_side: 320
likelihood:
  displacement_gain: 5.0
tracker:
  motion_noise: [0.25, 0.25, 0.005, 0.005]
template:
  scale_frames: confident
  scale_penalty: 1.0
  scale_interpolation: none
  history_span: clip
attention:
  reacquire_gate: 0.0
