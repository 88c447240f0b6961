# Variant of configs/target_aware.yaml: the size searched by DSST's own scale filter over its 33 sizes (as CSRT
# does), not by the translation filter's peak over 5 whole windows (SAMF's pool).
base: ../target_aware.yaml
template:
  scale_search: dsst
  scales: 33
