# Tight clearance (issue 11, variant 4): 0.05 mm radial clearance with a 0.5 mm, 45° chamfer.
geometry:
  radial_clearance_m: 0.00005  # [m] hole radius minus peg radius
  chamfer_m: 0.0005  # [m] 45° chamfer leg on the hole's rim
  ring_segments: 64  # [count] convex wall wedges around the bore (corner error 12.1 µm < 12.5 µm)
