# Ablation of configs/target_aware.yaml: ECO's sparse update (Danelljan et al. 2017, N_S = 6). The filter learns
# on every 6th confident frame instead of each, that frame blended in at 1 - (1 - 0.01)^6 = 0.0585 so that its
# memory in frames stays Staple's rate's: the model changes, and a window is learnt, 6 times less often.
base: ../target_aware.yaml
template:
  update_every: 6
