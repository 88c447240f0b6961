# A learned saliency map as one more static feature (fusion.learned): the first shipped network, TinySaliencyNet
# (configs/learned_saliency.yaml has the DUTS-TR one, far better), with the ECSSD-trained
# weights shipped in the package (saltorch/checkpoints/tiny_saliency_ecssd.pt; its training record, held-out
# images and max F beside it in tiny_saliency_ecssd.json), fused after contrast / center_surround /
# distribution with weight 0.25 (the four weights 0.3 / 0.45 / 0.25 / 0.25 are renormalised to sum 1).
# Train your own with
#   python experiments/train_saliency_cnn.py --out results/saliency_cnn
# and point fusion.learned.checkpoint at results/saliency_cnn/checkpoint.pt.
fusion:
  learned:
    module: saltorch.saliency.models:TinySaliencyNet
    checkpoint: saltorch:checkpoints/tiny_saliency_ecssd.pt
    weight: 0.25
    name: learned
