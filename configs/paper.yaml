# configs/paper.yaml: a commented dump of pih's built-in defaults, the paper's parameters.
# The defaults are the dataclasses in peg_env/config.py; pih reads this file only when it is
# passed as --config. tests/test_config.py keeps it equal to the dump; regenerate it with
#   python -c "from peg_env.config import dump_defaults; dump_defaults('configs/paper.yaml')"
# pih configuration, SI units (m, N, N·m, s); each key's comment: [unit] meaning.
geometry:
  peg_radius_m: 0.01  # [m] peg radius (paper: 20 mm peg); > 0
  radial_clearance_m: 0.001  # [m] hole radius minus peg radius (paper: 22 mm hole); > 0
  peg_length_m: 0.05  # [m] peg length below the F/T sensor site; > 0
  peg_mass_kg: 0.1  # [kg] peg mass (weight tared away by the sensor); > 0
  hole_depth_m: 0.025  # [m] from the top surface to the hole floor; > 0
  chamfer_m: 0.0  # [m] 45-degree chamfer leg on the hole's rim (0 = sharp edge); >= 0
  ring_segments: 48  # [count] convex wall wedges around the bore; >= 8 and a multiple of 4
  surface_outer_radius_m: 0.045  # [m] outer radius of the flat top surface; > 0
  friction: 0.3  # [1] Coulomb sliding friction coefficient peg/hole; >= 0
  hole_tilt_rad: 0.0  # [rad] hole axis tilted from world z by this (the approach stays along -z); >= 0
  hole_tilt_direction_rad: 0.0  # [rad] azimuth from +x toward which the hole axis leans
  grasp_offset_m: [0.0, 0.0]  # [m] peg axis off the sensor axis, x y in the flange frame (fixed: a calibration error)
  grasp_tilt_rad: 0.0  # [rad] peg axis tilted in the gripper by this (fixed); >= 0
  grasp_tilt_direction_rad: 0.0  # [rad] azimuth from +x toward which the peg axis (tip to sensor) leans
wrist:
  stiffness_n_per_m: [10000.0, 10000.0, 2000.0]  # [N/m] Kx Ky Kz
  rotational_stiffness_nm_per_rad: 20000.0  # [N·m/rad] each axis; stiff vs contact; > 0
  damping_ratio: 1.0  # [1] of each translational and rotational axis (1 = critical); > 0
  flange_mass_kg: 0.5  # [kg] apparent mass of the arm at the flange; > 0
  rotational_armature_kg_m2: 0.01  # [kg·m²] apparent rotational inertia of the arm; >= 0
  control_rate_hz: 280.0  # [Hz] paper: the robot's default control rate; > 0
  substeps: 4  # [count] physics steps per control tick (timestep = 1/(rate*substeps)); >= 1
  pose_repeatability_m: 0.0  # [m] ± pose repeatability (3σ): each lateral move lands N(0, (r/3)²) per axis off its target (paper robot: 3e-5); >= 0
  embodiment: cartesian  # [choice] what carries the sensor and the peg: 'cartesian' (this compliant 6-DoF chain hung from the world) or 'panda' (a Franka Panda under joint impedance, needs the [arm] extra; flange_mass_kg and rotational_armature_kg_m2 then do not apply); one of ('cartesian', 'panda')
  arm_base_xyz_m: [-0.5, 0.0, -0.1]  # [m] embodiment 'panda': the arm's base relative to the nominal hole's top centre (the hole sits on a table in front of it)
contact:
  solref_timeconst_s: 0.002  # [s] contact spring time constant (>= 2 timesteps); > 0
  solref_dampratio: 1.0  # [1] contact damping ratio; > 0
  solimp: [0.95, 0.99, 0.0005]  # [1, 1, m] solver impedance dmin, dmax, width
  impratio: 1.0  # [1] frictional-to-normal impedance ratio (elliptic cones); >= 1
  margin_m: 5.0e-06  # [m] contact detection margin per geom; a pair touches at twice it, so parts rest 2×margin apart (0 let a face landing across a wedge seam keep bogus lateral force: tests/test_physics.py); >= 0
  ccd_tolerance: 1.0e-10  # [m] convex collider tolerance (1e-6 gave bogus deep contacts); > 0
  ccd_iterations: 200  # [count] convex collider iteration cap; >= 1
  model: reference  # [choice] contact geometry: 'reference' (the wedge meshes themselves) or 'fast' (capsule spokes and bore boxes, measured equivalent on a flat rim: results/CONTACT_EQUIVALENCE.md); one of ('reference', 'fast')
sensor:
  force_noise_std_n: 0.0  # [N] Gaussian noise per force component (Fz too, unless fz_noise_std_n is set); >= 0
  torque_noise_std_nm: 0.0  # [N·m] Gaussian noise per torque component (Mz too, unless mz_noise_std_nm is set); >= 0
  lowpass_cutoff_hz: 0.0  # [Hz] first-order low-pass cutoff (0 = no filter); >= 0
  force_drift_n_per_sqrt_s: 0.0  # [N/√s] bias random walk per force component after the tare: std rate·√t; >= 0
  torque_drift_nm_per_sqrt_s: 0.0  # [N·m/√s] bias random walk per torque component after the tare: std rate·√t; >= 0
  force_resolution_n: 0.0  # [N] quantisation step of each force (0 = none); >= 0
  torque_resolution_nm: 0.0  # [N·m] quantisation step of each torque (0 = none); >= 0
  fz_noise_std_n: 0.0  # [N] Fz's own Gaussian noise, for sensors whose axial channel differs (0 = force_noise_std_n); >= 0
  mz_noise_std_nm: 0.0  # [N·m] Mz's own Gaussian noise (0 = torque_noise_std_nm); >= 0
  sample_rate_hz: 0.0  # [Hz] the sensor's own output rate: the control loop reads its last sample, held (zero-order hold); 0 = a fresh sample every control tick; >= 0
gac:
  approach_speed_m_per_s: 0.02  # [m/s] reference velocity v along the approach axis; > 0
  gamma: 0.5  # [1] discount of the force integral; in the open interval (0, 1)
  accommodation_gain_m_per_n_s: 0.002  # [m/(N·s)] K_a on the approach axis; > 0
  all_axes: false  # [bool] GAC on x, y, z instead of z only (rotation stays stiff)
probe:
  hover_height_m: 0.002  # [m] peg tip above the top surface at the probe start; > 0
  convergence_window_s: 0.15  # [s] window of the quasi-steady test and wrench mean; > 0
  force_tolerance_n: 0.01  # [N] max drift of each force's half-window mean; > 0
  torque_tolerance_nm: 0.0002  # [N·m] max drift of each moment's half-window mean; > 0
  min_contact_force_n: 0.5  # [N] |Fz| needed before a probe can count as converged; > 0
  settle_time_constants: 5.0  # [1] GAC time constants in contact before convergence; >= 0
  timeout_s: 30.0  # [s] time cap of one probe (the paper recorded 30 s); > 0
  move_speed_m_per_s: 0.05  # [m/s] speed of retract and lateral repositioning moves; > 0
  settle_time_s: 0.05  # [s] dwell after a repositioning move before probing; >= 0
  stop_rule: converged  # [choice] what ends a probe in contact: 'converged' (quasi-steady wrench) or 'contact_time' (contact_time_s after first contact); one of ('converged', 'contact_time')
  contact_time_s: 0.05  # [s] with stop_rule 'contact_time': probe length after first contact; > 0
  contact_window_s: 0.01  # [s] with stop_rule 'contact_time': the reported wrench is the mean over this last stretch; > 0
  transient_segments: 4  # [count] equal stretches of the contact transient whose mean wrenches form the transient summary; >= 1
episode:
  offset_range_m: 0.01  # [m] estimation error drawn from U[-r, r]^2 (paper: r = R); >= 0
  max_action_m: 0.01  # [m] bound of each lateral correction component per step; > 0
  max_probes: 10  # [count] paper: at most 10 attempts; >= 1
  divergence_limit_m: 0.015  # [m] paper: fail beyond 15 mm; the commanded position from the taught pose (a slide: from the hole); > 0
  insertion_depth_m: 0.005  # [m] peg tip this far below the top surface = inserted; > 0
  probe_cost: 0.01  # [1] reward subtracted per probe (insertion gives +1)
  charge_unused_probes: true  # [bool] a terminal failure (diverged, past the plate) also costs probe_cost for every probe left in max_probes, so giving up never pays better than trying
  observe_correction: false  # [bool] append accumulated correction (m) and probe index to the observation
  observe_transient: false  # [bool] append the probe's transient summary (transient_segments mean wrenches, N and N·m) to the observation
  observe_pose: false  # [bool] append the commanded and the measured flange x, y, z at the probe's end (m, world frame) to the observation
  tilt_action: false  # [bool] append a wrist tilt (rx, ry; rad) to the action: before descending, each probe turns the flange to it about the nominal tip (the robot's tool point), (0, 0) = level; the Cartesian wrist only
  max_tilt_rad: 0.05  # [rad] bound of each tilt component of the action (tilt_action); > 0
approach:
  mode: dmp  # [choice] "dmp": follow the DMP from the start; "hover": begin at rest there; one of ('dmp', 'hover')
  demonstration: ''  # [path] CSV/npz demonstration ("" = the one shipped with pih)
  start_xyz_m: [-0.1, 0.08, 0.15]  # [m] flange start, world frame (above the hover pose)
  start_jitter_m: 0.0  # [m] start drawn uniformly within ± this on each axis; >= 0
  duration_s: 0.0  # [s] DMP duration (0 = the demonstration's own); >= 0
variation:
  hole_tilt_max_rad: 0.0  # [rad] hole axis tilt drawn up to this, direction uniform; >= 0
  grasp_offset_max_m: 0.0  # [m] re-grasp: peg axis offset drawn up to this, direction uniform; >= 0
  grasp_tilt_max_rad: 0.0  # [rad] re-grasp: peg axis tilt drawn up to this, direction uniform; >= 0
  friction_range: [0.0, 0.0]  # [1] friction drawn U[lo, hi] (hi = 0: geometry.friction)
  rotational_stiffness_range_nm_per_rad: [0.0, 0.0]  # [N·m/rad] wrist rotational stiffness drawn log-uniformly in [lo, hi] (hi = 0: wrist.rotational_stiffness_nm_per_rad)
