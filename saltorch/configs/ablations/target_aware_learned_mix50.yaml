# configs/target_aware.yaml with the shipped DUTS-TR network's map (ablations/learned_alone.yaml: the learned
# map alone as the static map, the paper's motion maps on moving frames) mixed into the target map: the map the
# particles are scored on is 0.50 of it and 0.50 of the target colour model's (fusion.target.mix). A
# candidate of the cross-validated choice in docs/learning.md.
base: ../target_aware.yaml
fusion:
  features: []
  weights: []
  learned:
    module: saltorch.saliency.models:DUTSSaliencyUNet
    checkpoint: null
    weight: 1.0
    name: learned
  target: {mix: 0.50}
