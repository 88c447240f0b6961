# Variant of configs/target_aware.yaml: the particles drift by the estimate's last move before the walk, and the
# template's window is searched where that puts the object (the second-order dynamics of colour particle
# filters, Perez et al. 2002), not around the last box.
base: ../target_aware.yaml
tracker:
  motion: constant_velocity
