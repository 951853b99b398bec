# Friction (issue 11, variant 6): the peg/hole sliding friction drawn per episode.
variation:
  friction_range: [0.1, 0.8]  # [1] Coulomb coefficient drawn U[0.1, 0.8]
