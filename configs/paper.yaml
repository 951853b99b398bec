# pih configuration: SI units; each key's comment gives its unit and meaning.
geometry:
  peg_radius_m: 0.01  # m, paper: 20 mm peg
  radial_clearance_m: 0.001  # m, hole radius minus peg radius (paper: 22 mm hole)
  peg_length_m: 0.05  # m, peg length below the F/T sensor site
  peg_mass_kg: 0.1  # kg, peg mass (weight tared away by the sensor)
  hole_depth_m: 0.025  # m, from the top surface to the hole floor
  chamfer_m: 0.0  # m, 45-degree chamfer leg on the hole's rim (0 = sharp edge)
  ring_segments: 48  # count, convex wall wedges around the bore (multiple of 4)
  surface_outer_radius_m: 0.045  # m, outer radius of the flat top surface
  friction: 0.3  # 1, Coulomb sliding friction coefficient peg/hole
wrist:
  stiffness_n_per_m: [10000.0, 10000.0, 2000.0]  # N/m, Kx Ky Kz
  rotational_stiffness_nm_per_rad: 20000.0  # N·m/rad, each axis; stiff vs contact
  damping_ratio: 1.0  # 1, of each translational and rotational axis (1 = critical)
  flange_mass_kg: 0.5  # kg, apparent mass of the arm at the flange
  rotational_armature_kg_m2: 0.01  # kg·m², apparent rotational inertia of the arm
  control_rate_hz: 280.0  # Hz, paper: the robot's default control rate
  substeps: 4  # count, physics steps per control tick (timestep = 1/(rate*substeps))
contact:
  solref_timeconst_s: 0.002  # s, contact spring time constant (>= 2 timesteps)
  solref_dampratio: 1.0  # 1, contact damping ratio
  solimp: [0.95, 0.99, 0.0005]  # 1, 1, m: dmin, dmax, width
  impratio: 1.0  # 1, frictional-to-normal impedance ratio (elliptic cones)
  margin_m: 0.0  # m, contact detection margin
  ccd_tolerance: 1.0e-10  # m, convex collider tolerance (1e-6 gave bogus deep contacts)
  ccd_iterations: 200  # count, convex collider iteration cap
  model: reference  # -, contact geometry: "reference" (wedge meshes) or "fast" (spokes)
sensor:
  force_noise_std_n: 0.0  # N, Gaussian noise per force component
  torque_noise_std_nm: 0.0  # N·m, Gaussian noise per torque component
  lowpass_cutoff_hz: 0.0  # Hz, first-order low-pass cutoff (0 = no filter)
gac:
  approach_speed_m_per_s: 0.02  # m/s, reference velocity v along the approach axis
  gamma: 0.5  # 1, discount of the force integral, in (0, 1)
  accommodation_gain_m_per_n_s: 0.002  # m/(N·s), K_a on the approach axis
  all_axes: false  # GAC on x, y, z instead of z only (rotation stays stiff)
probe:
  hover_height_m: 0.002  # m, peg tip above the top surface at the probe start
  convergence_window_s: 0.15  # s, window of the quasi-steady test and wrench mean
  force_tolerance_n: 0.01  # N, max drift of each force's half-window mean
  torque_tolerance_nm: 0.0002  # N·m, max drift of each moment's half-window mean
  min_contact_force_n: 0.5  # N, |Fz| needed before a probe can count as converged
  settle_time_constants: 5.0  # 1, GAC time constants in contact before convergence
  timeout_s: 30.0  # s, time cap of one probe (the paper recorded 30 s)
  move_speed_m_per_s: 0.05  # m/s, speed of retract and lateral repositioning moves
  settle_time_s: 0.05  # s, dwell after a repositioning move before probing
episode:
  offset_range_m: 0.01  # m, estimation error drawn from U[-r, r]^2 (paper: r = R)
  max_action_m: 0.01  # m, bound of each lateral correction component per step
  max_probes: 10  # count, paper: at most 10 attempts
  divergence_limit_m: 0.015  # m, paper: fail beyond 15 mm from the true hole
  insertion_depth_m: 0.005  # m, peg tip this far below the top surface = inserted
  probe_cost: 0.01  # 1, reward subtracted per probe (insertion gives +1)
  observe_correction: false  # append accumulated correction (m) and probe index
approach:
  mode: dmp  # -, "dmp": follow the DMP from the start; "hover": begin at rest there
  demonstration: ''  # path, CSV/npz demonstration ("" = the one shipped with pih)
  start_xyz_m: [-0.1, 0.08, 0.15]  # m, flange start, world
  start_jitter_m: 0.0  # m, start drawn uniformly within ± this on each axis
  duration_s: 0.0  # s, DMP duration (0 = the demonstration's own)
