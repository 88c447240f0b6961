# Variant of configs/target_aware.yaml: LCT's two filters (Ma et al. 2015, long-term correlation tracking). A
# translation filter learns on every followed frame, doubted ones included, and answers for the particle
# score's template term; the filter of the confident frames alone keeps judging (LMCF's test), sizing and
# finding the lost target again. The rate is the one filter's, Staple's 0.01 (LCT's is 0.01 too).
base: ../target_aware.yaml
template:
  translation_frames: every
