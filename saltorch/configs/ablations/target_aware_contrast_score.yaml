# Variant of configs/target_aware.yaml (issue 12, item 4): the particle score's saliency term is the box's mean
# of F^2 minus the same mean over the ring of equal area around it (likelihood.object_score: contrast), so a
# particle that shrinks onto the target map's core no longer ties with the one that fits the target.
base: ../target_aware.yaml
likelihood:
  object_score: contrast
