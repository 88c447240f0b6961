# Variant of configs/target_aware.yaml: the template's spectra and responses by products with the DFT's matrices
# (saltorch/tracking/spectra.py), not torch's FFT: the same values up to float rounding, about 4x faster on the
# prime-sided cell grids target_aware's windows have (35x41 on tlp_CarChase2, 38x37 on a square box).
base: ../target_aware.yaml
template:
  transform: matrix
