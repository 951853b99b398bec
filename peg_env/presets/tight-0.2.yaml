# Tight clearance (issue 11, variant 4): 0.2 mm radial clearance, sharp edge. 48 wedges keep
# the bore polygon's corner error (21.9 µm) below a quarter of the clearance (50 µm).
geometry:
  radial_clearance_m: 0.0002  # [m] hole radius minus peg radius
  ring_segments: 48  # [count] convex wall wedges around the bore
