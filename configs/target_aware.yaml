# Beyond the paper: a target-aware tracker. The paper's F (bottom-up saliency) finds what stands out in the
# scene, which is the target only where the target is the scene's most salient thing; here each object's map
# is its colour model against its surround (saltorch.target, DAT's P(object | colour)), learnt on the first
# box and updated from confident estimates, eq. 14's colour reference is a running model instead of the last
# estimate (so drift does not become the reference), and the walk is wide enough for fast targets. Every value
# is a published default or the issue's prototype's, not tuned on the dev clips: DAT (Possegger et al. 2015)
# 16^3 bins, surround 1.9, update 0.05; Staple's model rate 0.05 for the reference; a walk of 0.25 box sizes
# and 300 particles. configs/default.yaml stays the paper's method.
fusion:
  target: {mix: 1.0, bins: 16, surround: 1.9, update: 0.05}
likelihood:
  reference: running
  reference_rate: 0.05
tracker:
  particles: 300
  motion_noise: [0.25, 0.25, 0.005, 0.005]
