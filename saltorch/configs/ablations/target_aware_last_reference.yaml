# Ablation of configs/target_aware.yaml: eq. 14's colour reference is the last estimate's (the paper's).
base: ../target_aware.yaml
likelihood:
  reference: last
