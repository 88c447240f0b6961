# Variant of configs/target_aware.yaml: the template's spectra and responses by products with the DFT's matrices
# (saltorch/tracking/spectra.py), not torch's FFT: the same values up to float rounding, 2.5-3.5x faster on the
# prime-sided cell grids target_aware's windows have.
base: ../target_aware.yaml
template:
  transform: matrix
