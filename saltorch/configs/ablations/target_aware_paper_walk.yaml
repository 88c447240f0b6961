# Ablation of configs/target_aware.yaml: the paper's random walk (0.08 box sizes) and 100 particles.
base: ../target_aware.yaml
tracker:
  particles: 100
  motion_noise: [0.08, 0.08, 0.005, 0.005]
