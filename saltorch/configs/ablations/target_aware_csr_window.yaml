# Control for target_aware_reliability_map: fHOG and Colour Names in CSR-DCF's larger window (padding 3, area
# 200^2 px) with target_aware's unconstrained filter (what the window does without the constraint).
base: ../target_aware.yaml
template:
  padding: 3.0
  area_side: 200
