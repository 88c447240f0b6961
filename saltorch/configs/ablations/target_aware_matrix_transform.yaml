# Variant of configs/target_aware.yaml: the template's spectra and responses by products with the DFT's matrices on
# both sides of every cell grid (saltorch/tracking/spectra.py), where target_aware takes torch's FFT on a side
# whose prime factors are at most 13: the same values up to float rounding, slower than the FFT on such a side.
base: ../target_aware.yaml
template:
  transform: matrix
