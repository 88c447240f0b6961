# Variant of configs/target_aware.yaml: the particles' walk in x and y scaled to the mean of the box's sides
# in both (tracker.walk_scale: mean_side) instead of each axis's own side, as the template's window grows by
# the mean side in x and y alike (Staple's padding): a thin target moves across its thin side as far as along
# its long one. The walk's 0.25 and the gate's reach are the same fractions; the gate follows the walk.
base: ../target_aware.yaml
tracker:
  walk_scale: mean_side
