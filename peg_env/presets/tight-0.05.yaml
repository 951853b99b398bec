# Tight clearance (issue 11, variant 4): 0.05 mm radial clearance, sharp edge. 64 wedges keep
# the bore polygon's corner error (12.1 µm) below a quarter of the clearance (12.5 µm).
geometry:
  radial_clearance_m: 0.00005  # [m] hole radius minus peg radius
  ring_segments: 64  # [count] convex wall wedges around the bore
