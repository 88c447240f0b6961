# Ablation of configs/target_aware.yaml: CSR-DCF's constrained filter on fHOG and Colour Names, as in
# target_aware_reliability_map, with the box's cells as its support instead of the segmentation (what the
# segmentation adds over the constraint alone).
base: ../target_aware.yaml
template:
  reliability: box
  channel_weights: true
  padding: 3.0      # CSR-DCF's window: the box grown by 3 x its mean side, resampled to 200^2 px
  area_side: 200
