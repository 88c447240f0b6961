# Ablation of configs/target_aware.yaml: CSR-DCF's constrained filter (Lukezic et al. 2017) on fHOG and
# Colour Names, its support the window's reliable cells from this project's own segmentation (the target map in
# the window, times CSR-DCF's central prior, labelled by the CRF of section 6 on the cell grid), its channels
# weighted by their learning reliability, in CSR-DCF's larger window (the constraint keeps the filter off
# the surround the window adds). CSR-DCF's published ADMM (4 steps), weights and window; the rest target_aware's.
base: ../target_aware.yaml
template:
  reliability: map
  channel_weights: true
  padding: 3.0      # CSR-DCF's window: the box grown by 3 x its mean side, resampled to 200^2 px
  area_side: 200
