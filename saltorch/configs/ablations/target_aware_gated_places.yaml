# Variant of configs/target_aware.yaml: a lost target's template is tried at the strongest windows of its target
# map among those inside the re-detection's gate, instead of the frame's strongest (which the gate then mostly
# throws away where look-alikes lie further off). Not adopted (docs/target_aware.md).
base: ../target_aware.yaml
attention:
  reacquire_places: gate
