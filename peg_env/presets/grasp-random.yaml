# Random grasp error (issue 11, variant 2): the peg is re-grasped every episode, up to 3 mm off
# the sensor axis and up to 2° tilted, each in a uniformly drawn direction.
variation:
  grasp_offset_max_m: 0.003  # [m] offset drawn U[0, 3 mm], direction U[0, 2π)
  grasp_tilt_max_rad: 0.03490658503988659  # [rad] tilt drawn U[0, 2°], direction U[0, 2π)
