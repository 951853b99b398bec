# Fixed grasp error (issue 11, variant 2): a calibration error, the same in training and test.
# The peg is held 3 mm off the sensor axis and tilted 2° in the gripper; the F/T sensor stays
# on the flange.
geometry:
  grasp_offset_m: [0.003, 0.0]  # [m] peg axis off the sensor axis, x y in the flange frame
  grasp_tilt_rad: 0.03490658503988659  # [rad] peg axis tilt in the gripper (2°)
  grasp_tilt_direction_rad: 1.5707963267948966  # [rad] azimuth the peg axis leans toward (+y)
