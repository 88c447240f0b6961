# Ablation of configs/target_aware.yaml: 1000 particles instead of 300 (issue 24's "seeds that agree": a clip
# whose outcome turns on the particle filter's draws, Human3 among them, should turn on them less).
base: ../target_aware.yaml
tracker:
  particles: 1000
