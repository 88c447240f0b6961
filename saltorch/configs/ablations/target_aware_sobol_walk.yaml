# Variant of configs/target_aware.yaml: the particles' walk drawn by randomised quasi-Monte Carlo
# (tracker.walk_draws: sobol): each step's normal draws made from a scrambled Sobol sequence through the
# normal's inverse CDF (quasi-Monte Carlo filtering, Guo and Wang 2006), handed to the particles in an order
# drawn every step, instead of independent Monte Carlo draws, so that the 300 particles cover the walk evenly
# and the cloud varies less from one seed to the next (issue 24's seeds that agree). The walk's deviations,
# the resampling and everything else are target_aware's.
base: ../target_aware.yaml
tracker:
  walk_draws: sobol
