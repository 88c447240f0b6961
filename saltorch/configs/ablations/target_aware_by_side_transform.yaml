# Variant of configs/target_aware.yaml: each side of the template's spectra and responses transformed by torch's
# FFT where the side's prime factors are all at most 13 (the radices FFT libraries have kernels for), by the DFT's
# matrix where not (saltorch/tracking/spectra.py): the FFT's values bit for bit on a grid of two such sides
# (David's 39x36), the matrices' speed on a prime-sided one (35x41 on tlp_CarChase2, 38x37 on a square box).
base: ../target_aware.yaml
template:
  transform: by_side
