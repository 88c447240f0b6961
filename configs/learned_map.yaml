# A learned saliency map as one more static feature (fusion.learned): the network an import path names, with
# its weights from a state_dict checkpoint, fused after contrast / center_surround / distribution with weight
# 0.25 (the four weights 0.3 / 0.45 / 0.25 / 0.25 are renormalised to sum 1). Make the checkpoint with
#   python experiments/train_saliency_cnn.py --out results/saliency_cnn
fusion:
  learned:
    module: saltorch.models:TinySaliencyNet
    checkpoint: results/saliency_cnn/checkpoint.pt
    weight: 0.25
    name: learned
