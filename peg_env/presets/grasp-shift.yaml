# Fixed lateral grasp error (issue 11, variant 2, offset alone): the peg's axis parallel to the
# sensor's but 3 mm off it, the same in training and test. It separates the paper's claim
# ("works even when the axis of the peg is not aligned with the F/T sensor") from the 2° tilt
# of grasp-offset.yaml, which makes the face touch on one edge.
geometry:
  grasp_offset_m: [0.003, 0.0]  # [m] peg axis off the sensor axis, x y in the flange frame
