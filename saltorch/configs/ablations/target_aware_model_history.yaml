# Ablation of configs/target_aware.yaml: LMCF's confidence against the means of the frames the filter still
# remembers: over the frames so far until they outnumber its memory (1 / template.update, 100 frames), then
# running means at its rate, instead of the means over the whole clip. A target whose look changed while it
# was doubted (the models frozen) is trusted, and learnt from, again within the filter's memory, not only
# once the clip's early peaks are outweighed.
base: ../target_aware.yaml
template:
  history_span: model
