# Tight clearance (issue 11, variant 4): 0.2 mm radial clearance with a 0.5 mm, 45° chamfer.
geometry:
  radial_clearance_m: 0.0002  # [m] hole radius minus peg radius
  chamfer_m: 0.0005  # [m] 45° chamfer leg on the hole's rim
  ring_segments: 48  # [count] convex wall wedges around the bore (corner error 21.9 µm < 50 µm)
