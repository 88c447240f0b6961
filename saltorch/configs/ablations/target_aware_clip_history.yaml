# Ablation of configs/target_aware.yaml: LMCF's means over the whole clip (every frame judged since the first,
# target_aware before its means over the filter's memory, docs/target_aware.md). A long clip's early peaks then
# keep a target whose look changed while it was doubted (its models frozen) doubted, and unlearnt, for longer.
base: ../target_aware.yaml
template:
  history_span: clip
