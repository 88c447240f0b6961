# Variant of configs/target_aware.yaml: the size found between the scale search's 2 % steps
# (template.scale_interpolation: parabola, fDSST's sub-grid interpolation of the scale scores, Danelljan et al.
# 2017): the vertex of the parabola through the best window's penalised peak and its neighbours'. With the
# penalty alone a size sticks at a window until another answers 2.6 % better, then jumps a whole step, so a
# seed or a sub-pixel start that moves one peak across that line moves the size by 2 % for the rest of the
# clip (issue 24's seeds and shifted starts; docs/target_aware.md). The penalty and everything else are
# target_aware's.
base: ../target_aware.yaml
template:
  scale_interpolation: parabola
