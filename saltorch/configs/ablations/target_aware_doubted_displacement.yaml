# Variant of configs/target_aware.yaml: eq. 14's displacement term counted only on the frames the template
# doubts (likelihood.displacement_frames: doubted). Without the term (target_aware_no_displacement) a fast
# target's box follows it, but where the evidence is weak a sub-pixel start decides the clip; here a confident
# frame's box moves as far as the walk and the evidence take it, and a doubted one is held near the last box.
base: ../target_aware.yaml
likelihood:
  displacement_frames: doubted
