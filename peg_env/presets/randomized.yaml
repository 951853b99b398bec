# Randomised (issue 11, variant 7): every per-episode variant drawn together, on the real sensor
# and robot. The clearance stays the paper's 1 mm: geometry cannot change without recompiling
# (use a tight-* preset for that). The sensor is real-sensor.yaml's: the Robotiq FT 300-S from
# public figures (sources in ft300.yaml; [manual p34] and [spec, secondary] as named there).
variation:
  hole_tilt_max_rad: 0.05235987755982988  # [rad] hole tilt drawn U[0, 3°], direction uniform
  grasp_offset_max_m: 0.003  # [m] re-grasp offset drawn U[0, 3 mm], direction uniform
  grasp_tilt_max_rad: 0.03490658503988659  # [rad] re-grasp tilt drawn U[0, 2°], direction uniform
  friction_range: [0.1, 0.8]  # [1] friction drawn U[0.1, 0.8]
  rotational_stiffness_range_nm_per_rad: [5.0, 100.0]  # [N·m/rad] drawn log-uniformly
sensor:
  force_noise_std_n: 0.1  # [N] per-sample noise std of Fx, Fy, Fz (units sold from 10/2017; earlier: 1.2 N Fx Fy, 0.5 N Fz) [spec, secondary]
  torque_noise_std_nm: 0.005  # [N·m] per-sample noise std of Mx, My [spec, secondary]; Mz NOT PUBLISHED, taken equal
  force_resolution_n: 0.01  # [N] transport step: forces sent as integers of 0.01 N [manual p34]
  torque_resolution_nm: 0.001  # [N·m] transport step: moments sent as integers of 0.001 N·m [manual p34]
  sample_rate_hz: 100.0  # [Hz] data stream rate; the 280 Hz loop reads the last sample, held [manual p34]
  force_drift_n_per_sqrt_s: 0.0  # [N/√s] NOT PUBLISHED for the FT 300: no drift modelled (see mini45.yaml for the only public drift figure)
  torque_drift_nm_per_sqrt_s: 0.0  # [N·m/√s] NOT PUBLISHED: no drift modelled
  lowpass_cutoff_hz: 0.0  # [Hz] the sensor's internal filtering is NOT PUBLISHED: none modelled
wrist:
  pose_repeatability_m: 0.00003  # [m] ± (3σ) the paper's robot (MELFA RV-5AS-D: ±0.03 mm); not a sensor figure
