# Ablation: the paper's product form of the particle weight, F^a Sc^b exp(-Tc), instead of exp(a F + b Sc - Tc)
# (eqs. 3, 16). The gains are kept, so a and b become exponents: only the form changes.
likelihood:
  form: product
