# Ablation of configs/target_aware.yaml: the paper's loss test on F instead of the template's confidence (every
# model learns on every frame the object is held; no search for the known target).
base: ../target_aware.yaml
attention:
  confidence: saliency
