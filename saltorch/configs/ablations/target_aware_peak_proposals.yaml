# Ablation of configs/target_aware.yaml: 30 of the 300 particles drawn about the correlation filter's peak
# each frame (template.proposals, MCPF's proposal) instead of by the random walk.
base: ../target_aware.yaml
template:
  proposals: 30
