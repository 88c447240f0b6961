# Variant of configs/target_aware.yaml: the template's spectra and responses by torch's FFT on both sides of every
# cell grid (target_aware until its by_side transform): the same values up to float rounding, the same tracks on
# a grid whose sides factor into 2 to 13 (David's 39x36), and several times slower on a prime-sided one (35x41 on
# tlp_CarChase2, 38x37 on a square box).
base: ../target_aware.yaml
template:
  transform: fft
