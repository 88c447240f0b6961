# Variant of configs/target_aware.yaml: MCPF's move (Zhang et al. 2017, the particles moved by the correlation
# filter toward its modes before they are weighed, so that fewer suffice and runs vary less): each walked
# particle shifted by whole cells to the template's highest cell within 0.25 x the box's mean side of its own
# (the walk's step, tracker.motion_noise: a particle looks as far as one step of the walk; not fitted).
base: ../target_aware.yaml
template:
  mode_reach: 0.25
