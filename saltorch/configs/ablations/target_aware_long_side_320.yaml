# Ablation of configs/target_aware.yaml: frames shrunk to a long side of 320 (the paper's maps' size and the
# default's), as the config before this one was run; on the dev clips, whose frames are up to 640 wide, the
# small targets seen from drones keep half their pixels or less.
base: ../target_aware.yaml
data:
  max_side: 320
