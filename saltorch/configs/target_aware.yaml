# Beyond the paper: a target-aware tracker. The paper's F (bottom-up saliency) finds what stands out in the
# scene, which is the target only where the target is the scene's most salient thing. Here each object has
# models of its own, learnt on the first box and updated from confident frames only:
# - its colour against its surround (saltorch.tracking.target, DAT's P(object | colour)) replaces F;
# - a correlation filter on its window's cells, described as Staple does (Felzenszwalb's HOG and the grey
#   level, saltorch.tracking.template) beside the cells' Colour Names (van de Weijer et al. 2009's table, as
#   CSR-DCF and ECO-HC use them): its response at each particle's centre is a fourth term of the particle
#   score, it searches the box's size, and its confidence (LMCF's
#   peak and APCE test, against their means over the tracked frames its filter remembers) freezes the models on
#   occluded frames, loses the target, and finds it again;
# - eq. 14's colour reference is a running model instead of the last estimate (so drift does not become the
#   reference), and the walk is wide enough for fast targets;
# - the box's size is the scale search's alone, on every frame, as Staple and DSST find it (the particles walk in
#   position only; only the models' updates wait for a confident frame), and a lost target is found again only
#   within the reach of the filter's walk since the loss (Bar-Shalom and Fortmann's 99 % validation gate in 2-D)
#   of where it was lost or of where its filter, still following, is;
# - a size changes only where a window answers clearly better than the current size's (SiamFC's scale
#   penalty, Bertinetto et al. 2016: the other windows' peaks count 0.9745 times theirs), so that the 2 % steps
#   do not walk the size on noise;
# - the size is found between the scale search's 2 % steps, at the vertex of the parabola through the best
#   window's penalised peak and its neighbours' (fDSST interpolates its scale scores between the sampled
#   scales), so that a seed or a sub-pixel start moves the size by part of a step, not a whole one;
# - the particles are weighed without eq. 14's displacement term: the walk that draws them about the last box
#   is the filter's motion prior already, and the term counted it a second time;
# - frames are tracked at their own size up to a long side of 640 (VGA, the dev clips' largest; the anchors,
#   CSRT among them, are published on frames at their own size) rather than the paper's maps' 320, so that a
#   small target's window and colours are read from the pixels the clip has, not from a frame whose sides
#   shrank by a third to a half;
# - each side of the template's spectra is transformed by the FFT where its prime factors are at most 13 and by
#   the DFT's matrix where not (template.transform: by_side): the same filter up to float rounding, faster on the
#   prime-sided grids a box's aspect often gives (35x41, 38x37).
# Every value is a published default or the issue's prototype's, none tuned on the dev clips: DAT (Possegger
# et al. 2015) 16^3 bins, surround 1.9, update 0.05; Staple's (Bertinetto et al. 2016) model rate 0.05 for the
# reference, its filter (section template's defaults, with its fHOG features) and its merge factor 0.3
# (template : colour = 0.7 : 0.3 of the object gain 40, so template_gain = 40 x 0.7 / 0.3); DSST's scale step
# 1.02 over 5 scales; SiamFC's scale penalty 0.9745; LMCF's (Wang et al. 2017) confidence ratios, against
# means over the frames the filter remembers (its own rate's 100); a walk of 0.25 box sizes and 300 particles.
# The Colour Names were added after three seeds and two shifted starts on the dev clips, the size by the scale
# search alone and the gate after three seeds of each, the scale penalty after three seeds and two shifted
# starts, the long side 640 after three seeds and two shifted starts, the interpolated size and no displacement
# term together after three seeds and two shifted starts and the cross-validation by halves, the by-side
# transform for its speed after three seeds and two shifted starts, the means over the filter's memory after
# three seeds, two shifted starts and the cross-validation by halves (docs/target_aware.md).
# configs/default.yaml stays the paper's method; configs/ablations/target_aware_*.yaml each leave one part out.
# One torch thread: the thread count the results were tracked at (the boxes depend on it), and on a machine of
# two cores the faster on 640x360 frames: the second core reads the frames ahead and takes half of the scale
# search's windows (saltorch.tracking.cores; docs/speed.md).
threads: 1
data:
  max_side: 640
fusion:
  target: {mix: 1.0, bins: 16, surround: 1.9, update: 0.05}
likelihood:
  reference: running
  reference_rate: 0.05
  template_gain: 93.33
  displacement_gain: 0.0
tracker:
  particles: 300
  motion_noise: [0.25, 0.25, 0.0, 0.0]
template:
  features: fhog_cn
  scales: 5
  scale_frames: every
  scale_penalty: 0.9745
  scale_interpolation: parabola
  transform: by_side
  history: every   # with the confident frames alone a drifting target was never trusted again (Car4, Human3)
  history_span: model   # the means over the filter's memory (1 / update frames), not over the whole clip
attention:
  confidence: template
  reacquire_gate: 3.03
