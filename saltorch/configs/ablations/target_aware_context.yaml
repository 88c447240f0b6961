# Variant of configs/target_aware.yaml: CACF's context (Mueller et al. 2017, context-aware correlation filter
# tracking). The filter also learns to answer 0 on the four windows one box height above and below and one box
# width left and right of the target, so that a look-alike beside it answers less; their energy is weighted by
# Staple-CA's 0.5 (its denominator summed over the channels, as this filter's is).
base: ../target_aware.yaml
template:
  context_weight: 0.5
