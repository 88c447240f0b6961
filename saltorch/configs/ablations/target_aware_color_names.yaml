# Ablation of configs/target_aware.yaml: the correlation filter on fHOG beside the cells' Colour Names
# (template.features: fhog_cn, 39 channels), as CSR-DCF and ECO-HC, instead of fHOG alone.
base: ../target_aware.yaml
template:
  features: fhog_cn
