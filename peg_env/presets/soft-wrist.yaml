# Soft wrist rotation (issue 11, variant 3): a finite rotational stiffness, so the peg tilts on
# the rim (static tilt M/k, tests/test_variants.py). Critically damped with the default
# armature (1e-2 kg·m²); probes converge and stay stable from 5 to 100 N·m/rad.
wrist:
  rotational_stiffness_nm_per_rad: 20.0  # [N·m/rad] each rotational axis (paper preset: 2e4)
