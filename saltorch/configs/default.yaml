# saltorch default: the paper's full method (static or motion saliency by the frame difference, saliency-ratio
# fusion, particle weights exp(a F + b Sc - Tc), attention establishing / following / shifting) on the built-in
# synthetic clip. Every key is documented in saltorch/config.py; override any of them on the command line:
# python -m saltorch.run configs/default.yaml tracker.particles=200 data.path=../shared/data/tracking/David
seed: 0
device: cpu                      # cpu | cuda | cuda:N
threads: 2                       # torch threads while tracking (the boxes depend on the count: part of the config)

data:
  path: ""                       # clip folder (OTB style), video file or image glob; "" = built-in synthetic clip
  groundtruth: ""                # ground truth for a video or a glob (OTB text, 1-based x,y,w,h per line)
  max_side: 320                  # frames with a longer side are shrunk (boxes scaled); null keeps the size
  max_frames: null               # track only the first N frames; null = all
  on_bad_frame: stop             # a frame that does not decode mid-clip: stop | skip | hold (docs/data.md)
  synthetic:
    scenario: moving_object      # moving_object | camera_pan | illumination_ramp | partial_occlusion |
                                 # shape_scale_change | attention_shift | multi_object | full_occlusion |
                                 # leave_and_return | distractor_crossing
    frames: null                 # null: the scenario's own length (120 for the last three, else 60)
    height: 240
    width: 320

features:
  contrast:                      # multi-scale contrast, eq. 4 (local)
    levels: 6                    # Gaussian pyramid levels, original included ([Liu07]: 6)
    window: 9                    # neighbourhood side: 3 = the paper's 8-neighbourhood, 9 = [Liu07]
    color_space: lab             # rgb | lab
    working_side: 160            # long side the image is shrunk to first; null = full size
  center_surround:               # center-surround histogram, eq. 5 (regional)
    color_space: lab
    bins: 4                      # per channel
    mode: joint                  # joint (bins^3 colour bins) | per_channel
    working_side: 80             # long side of the internal resolution; null = full size
    stride: 2                    # grid step of the rectangle centres (working pixels)
    sizes: [0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7]   # rectangle sides, fractions of min(H, W)
    aspect_ratios: [0.5, 0.75, 1.0, 1.5, 2.0]
  distribution:                  # colour spatial distribution (global)
    method: segmentation         # segmentation (eq. 6, the paper) | gmm ([Liu07])
    segmentation:
      sigma: 0.5                 # Felzenszwalb-Huttenlocher smoothing, scale k, smallest segment
      k: 300.0
      min_size: 100
      per_channel: true          # segment R, G, B apart and merge, as the paper
      palette_levels: 8          # quantisation of segment mean colours into indexed colours
      working_side: 96
      spread: mean               # mean | sum (the printed formula)
      score: complement          # complement (1 - normalised spread) | inverse (1 / spread)
      center_weighting: true
    gmm:
      color_space: lab
      components: 8
      iterations: 10
      working_side: 64
      center_weighting: true
  motion:                        # the same operators on the dense motion field (eqs. 7-9)
    min_relative_motion: 0.5     # px: a field that moves less than this against its mean gives zero maps
    contrast: {levels: 6, window: 3, working_side: 160}
    center_surround: {range: 6.0, bins: 7, mode: joint, working_side: 64, stride: 2,
                      sizes: [0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7], aspect_ratios: [0.5, 0.75, 1.0, 1.5, 2.0]}
    distribution: {components: 5, iterations: 5, working_side: 64, center_weighting: false}

flow:                            # the motion field: pyramidal Lucas-Kanade, then the Gaussian "lighting" splat
  backend: opencv                # opencv (cv2.calcOpticalFlowPyrLK, the reference) | torch (batched, GPU)
  points: shi_tomasi             # shi_tomasi | grid
  max_points: 500
  spacing: 8.0                   # grid spacing, px
  margin: 10
  win_size: 21
  levels: 3
  sigma: 2.5                     # splat spot width, px (8 blurred the maps: the box lagged the object)
  min_weight: 0.1

fusion:                          # F = sum_k w_k f_k (eq. 10)
  features: [contrast, center_surround, distribution]
  weights: [0.3, 0.45, 0.25]     # fixed: the paper's local / regional / global (detection, weighting: fixed)
  motion_features: [motion_contrast, motion_center_surround, motion_distribution]
  motion_weights: [0.3, 0.45, 0.25]
  weighting: saliency_ratio      # saliency_ratio (eqs. 10, 11) | fixed
  enlarge: 1.5                   # the previous box is enlarged by this for the saliency ratio
  selection: auto                # auto | static | motion | both
  band: 0.1                      # border band, fraction of the short side
  smoothing: 2.0                 # Gaussian sigma of the frames before the difference, px
  border_threshold: 0.003        # background still: mean |difference| in the band below this
  whole_threshold: 0.0001        # scene moving: mean |difference| over the image above this
  target:                        # beyond the paper (configs/target_aware.yaml): the target's colour map in F
    mix: 0.0                     # 0: the paper's F | 1: the target map replaces F | between: a mix
    bins: 16                     # per RGB channel (DAT)
    surround: 1.9                # the surround is the box grown this many times (DAT)
    update: 0.05                 # model update rate from confident estimates (DAT)
    distractors: false           # DAT's distractor-aware part: a second model, the object against look-alikes,
    distractor_ratio: 0.5        # windows of the box's size holding this fraction of the box's mean P, found
    search_padding: 2.0          # in the box grown by this many times its longer side; the map: both models' mean

detection:                       # attention establishing (tracker.init: saliency), section 6
  method: crf                    # crf | threshold (the fused map, Otsu or detection.threshold)
  solver: min_cut                # min_cut (exact, PyMaxflow) | mean_field (differentiable)
  pairwise_weight: 1.0
  unit_peak: true                # scale the maps so their weighted sum peaks at 1 (hand-set lambdas)
  iterations: 10                 # mean field only
  temperature: 0.5               # mean field only
  threshold: null
  box_fraction: 0.95             # smallest box holding this fraction of the salient pixels ([Liu07])

likelihood:                      # particle weights, eqs. 3 and 12-16 (a gain of 0 leaves its term out)
  form: exponential              # exponential: exp(a F + b Sc - Tc) | product: F^a Sc^b exp(-Tc)
  object_gain: 40.0              # a: saliency inside the box (eq. 12)
  object_score: mean             # mean (eq. 12) | contrast (beyond the paper: minus the same over the equal-area ring)
  spatial_gain: 10.0             # b: edges along the border (eq. 13)
  band: 2.0                      # half-width of the border band
  band_unit: pixels              # pixels | fraction (of min(w, h))
  edges: sobel                   # sobel | canny
  displacement_gain: 5.0         # beta1: the move from the last box, relative to its size (eq. 14)
  histogram_gain: 60.0           # beta2: chi2 between colour histograms of the box and the last box (eq. 14)
  histogram_bins: 4              # per RGB channel
  histogram_stride: 2
  soft_histograms: false         # linear colour binning (the chi2 differentiable in the colours too)
  inside_only: false             # the border band of eq. 13 only inside the box
  displacement_scale: box        # box (the move in box sizes) | pixels
  reference: last                # eq. 14's colour reference: last (the paper) | first | running
  reference_rate: 0.05           # running: blended with each estimate's at this rate
  template_gain: 0.0             # beyond the paper: + gain x the template's response at the particle (0: off)

tracker:
  init: saliency                 # saliency (the CRF detection on frame 1) | groundtruth (its true box)
  particles: 100
  motion_noise: [0.08, 0.08, 0.005, 0.005]   # random-walk std of x, y, w, h as fractions of box w, h
  walk_draws: gaussian           # gaussian (eq. 15, Monte Carlo) | sobol (beyond the paper: quasi-Monte Carlo)
  speed_noise_gain: 0.0          # beyond the paper: x, y walk widened to this x the recent speed (0: eq. 15)
  max_motion_noise: 0.3          # ... at most this
  min_size: 4.0
  resample: systematic           # systematic | multinomial | stratified | residual
  ess_fraction: 1.0              # resample when ESS < fraction * N (1.0: every frame)
  estimate: mean                 # mean | best
  motion: random_walk            # random_walk (eq. 15) | constant_velocity (beyond the paper: drift by the last move)
  batch_frames: 16               # frames mapped at once (a live source's box comes up to two batches late)
  objects: 1                     # K objects at once, one filter each (the others' boxes suppressed in its map)

attention:                       # attention shifting (section 7): is the held object still there, and what then
  shift: redetect                # redetect (the CRF on the frame) | filter (spread the particles) | none
  drop_ratio: 0.35               # lost when F(box) stays under this fraction of its running level ...
  patience: 5                    # ... for this many frames
  momentum: 0.9                  # running level of F
  min_inside: 0.5                # lost when less than this fraction of the box is inside the frame
  min_contrast: 2.0              # a new object's box must hold this many times the frame's mean saliency
  min_area: 0.005                # and cover this fraction of the frame
  settle_frames: 5               # after a shift, detections overlapping the box refine it
  cut_ratio: 4.0                 # a scene cut (all objects re-detected): the frame difference over this x its
  cut_min: 0.1                   # recent median and over this (0: never)
  suppress_enlarge: 1.2          # several objects: the held boxes, grown by this, are zeroed in the others' maps
  confidence: saliency           # beyond the paper: saliency (the checks above) | template (its PSR)
  search_frames: 150             # template: a target that left is searched for as itself this long, then shifted
  redetect: places               # template: the lost target looked for at its map's strongest places | crf (also
                                 # at the box of the CRF with its target map as the unary)
  reacquire_gate: 0.0            # template: a place found counts only within this many sigmas of the walk's spread
                                 # since the loss, about the lost box or the filter's (3.03: 99 % in 2-D); 0: anywhere

template:                        # beyond the paper: the object's correlation filter (Staple's defaults), built
  features: hog                  # when likelihood.template_gain > 0, scales > 1 or attention.confidence: template;
                                 # the cells' features: hog (9 unsigned orientations and the grey level) | fhog
                                 # (Staple's: Felzenszwalb's HOG, signed and unsigned, and the grey level)
  cell: 4
  padding: 1.0                   # the window: the box grown by this x its mean side
  area_side: 150                 # the window resampled to this side^2 px
  smooth_grid: false             # true: the cell grid's sides 2^a 3^b 5^c (fast FFTs), not the nearest integer
  transform: fft                 # fft | matrix | by_side (the DFT's matrices; by_side: each side the fast way)
  sigma: 0.0625                  # the label's sigma over the target's side (1/16)
  regularization: 0.001          # lambda
  update: 0.01                   # learning rate from confident frames
  update_every: 1                # ECO's sparse update (its 6): learn on every k-th of them, at 1 - (1 - update)^k
  scales: 1                      # sizes searched per frame (1: no scale step)
  scale_step: 1.02               # DSST's
  scale_search: windows          # windows (the filter's peak over `scales` windows, SAMF) | dsst (DSST's 1-D
                                 # scale filter over `scales` sizes of the target, as CSRT; scale_model_area,
                                 # scale_sigma, scale_rate and scale_regularization are DSST's 512, 0.25, 0.025, 0.01)
  scale_frames: confident        # the frames whose size is searched: confident | every (every followed frame)
  scale_penalty: 1.0             # the windows other than the current size score this x their peak (SiamFC: 0.9745)
  scale_damping: 1.0             # the size moves this share of the way to the best window's (SiamFC: 0.59)
  scale_interpolation: none      # or parabola: the size between the steps, at the peaks' vertex (fDSST's sub-grid scores)
  update_window: found           # or nearest: between the steps the update learns on the nearest searched window
  peak_ratio: 0.7                # LMCF's: a frame is confident when its response's peak and APCE are at least
  apce_ratio: 0.45               # these fractions of their means over the confident frames (else no model learns)
  history: confident             # the frames those means are over: confident | every (every tracked frame, so a
                                 # drifting target whose frozen models answer ever less is trusted again)

output:
  dir: results
  name: ""                       # run folder under dir; "" = <config file stem>-<clip name>
  video: true
  plots: true
