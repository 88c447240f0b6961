# Ablation: [Liu07]'s GMM colour spatial distribution as the global feature instead of the paper's
# segmentation-based one (eq. 6).
features:
  distribution:
    method: gmm
