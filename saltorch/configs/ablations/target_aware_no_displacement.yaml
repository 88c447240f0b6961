# Variant of configs/target_aware.yaml: particles weighed without eq. 14's displacement term (beta1, the box's
# move relative to its size): the walk that draws the particles about the last box is already the filter's
# motion prior, and the term counts it a second time, holding a fast target's box back. Eq. 14's colour chi2
# against the running reference stays.
base: ../target_aware.yaml
likelihood:
  displacement_gain: 0.0
