# A real F/T sensor and a real robot (issue 11, variant 5), from public figures (issue 21): the
# Robotiq FT 300-S, the most common cobot wrist sensor of ../shared/sensors.md, so this preset
# is ft300.yaml's sensor section (its header lists the sources; short names below). mini45.yaml
# and hex-e.yaml model the other sensors of the list. Before issue 21 this preset held assumed
# Mini45-class figures (0.03 N noise, a 1/16 N step, drift); results/ were regenerated with these.
# [manual p34]: Robotiq FT 300-S Instruction Manual, sec. 4.4.2 "Data Stream", p. 34 (mirror:
#   manualshive.com/en/manual/robotiq/ft-300-s/1471343?page=34).
# [spec, secondary]: the manual's "signal noise" specification, as quoted in public driver code.
# What no source gives is marked NOT PUBLISHED and switched off, not invented.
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
