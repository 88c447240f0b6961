# Variant of configs/target_aware.yaml: eq. 14's displacement term, at the paper's gain (5), counted only on the
# frames the template doubts (likelihood.displacement_frames: doubted). Without the term (target_aware) a fast
# target's box follows it; here a confident frame's box moves as far as the walk and the evidence take it, and a
# doubted one is held near the last box.
base: ../target_aware.yaml
likelihood:
  displacement_gain: 5.0
  displacement_frames: doubted
