# saltorch default: the first end-to-end tracker (multi-scale contrast, eq. 12, random walk, systematic
# resampling, weighted mean) on the built-in synthetic clip. Every key is documented in saltorch/config.py;
# override any of them on the command line: python -m saltorch.run configs/default.yaml tracker.particles=200
seed: 0
device: cpu                      # cpu | cuda | cuda:N

data:
  path: ""                       # clip folder (OTB style), video file or image glob; "" = built-in synthetic clip
  groundtruth: ""                # ground truth for a video or a glob (OTB text, 1-based x,y,w,h per line)
  max_side: 320                  # frames with a longer side are shrunk (boxes scaled); null keeps the size
  max_frames: null               # track only the first N frames; null = all
  synthetic:
    scenario: moving_object      # moving_object | camera_pan | illumination_ramp | partial_occlusion |
                                 # shape_scale_change | attention_shift | multi_object
    frames: 60
    height: 240
    width: 320

features:
  contrast:                      # multi-scale contrast, eq. 4
    levels: 6                    # Gaussian pyramid levels, original included ([Liu07]: 6)
    window: 3                    # neighbourhood side: 3 = the paper's 8-neighbourhood, 9 = [Liu07]
    color_space: rgb             # rgb | lab

fusion:
  features: [contrast]
  weights: [1.0]

detection:                       # init: saliency
  threshold: null                # on the [0, 1] map; null = Otsu
  box_fraction: 0.95             # smallest box holding this fraction of the salient pixels ([Liu07])

tracker:
  init: groundtruth              # groundtruth | saliency
  particles: 100
  object_gain: 40.0              # a in w ~ exp(a * F(X))
  motion_noise: [0.08, 0.08, 0.005, 0.005]   # random-walk std of x, y, w, h as fractions of box w, h
  min_size: 4.0
  resample: systematic           # systematic | multinomial | stratified | residual
  ess_fraction: 1.0              # resample when ESS < fraction * N (1.0: every frame)
  estimate: mean                 # mean | best
  batch_frames: 16

output:
  dir: results
  video: true
  plots: true
