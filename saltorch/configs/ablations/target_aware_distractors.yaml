# Variant of configs/target_aware.yaml with DAT's distractor-aware colour model (Possegger et al. 2015, its
# published settings): look-alikes near the target teach a second model, the object against them, and the
# target map is the mean of the two, so a colour the target shares with a nearby look-alike counts for less.
base: ../target_aware.yaml
fusion:
  target: {distractors: true}
