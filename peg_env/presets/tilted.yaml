# Directional misalignment (issue 11, variant 1): the hole's axis tilted by up to 3° about a
# horizontal axis in any direction, drawn per episode; the approach stays along world -z.
variation:
  hole_tilt_max_rad: 0.05235987755982988  # [rad] tilt drawn U[0, 3°], direction U[0, 2π)
