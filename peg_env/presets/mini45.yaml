# ATI Mini45 SI-145-5 (issue 21), from public figures, all SECONDARY (quoted by others, no
# vendor page found in the stored material):
#   [ati, secondary] the vendor's product page quoted in public code: range ±145 N (Fx, Fy),
#                ±290 N (Fz); resolution 1/16 N (forces), 1/752 N·m (moments); stiffness
#                Kx = Ky = 7.4e7 N/m, Kz = 9.8e7 N/m (far stiffer than the wrist: not modelled).
#   [lab, secondary] one lab's notes in public code, a Mini45 on a 2 kHz DAQ: noise σ of 20 ms
#                averages 0.015 N (Fz), 0.002 N (lateral); zero drift up to 0.17 N over 10 min.
# Resolution is not noise: ATI defines it after discarding a few noise counts, so it is neither
# a noise std nor the converter's step. The noise below comes from the lab's σ; the converter's
# count step is finer than the noise and NOT PUBLISHED, so no quantisation is modelled. The lab's
# per-sample σ at 280 Hz is about 0.035 N (Fz), about half the 1/16 N resolution, as a resolution
# with noise counts discarded should be.
sensor:
  force_noise_std_n: 0.0047  # [N] Fx, Fy: the lab's 0.002 N σ of 20 ms averages scaled to one 280 Hz tick (3.6 ms) for white noise, ×√(0.020·280) = ×2.37 [lab, secondary]
  fz_noise_std_n: 0.0355  # [N] Fz: the lab's 0.015 N of 20 ms averages, ×2.37 as above [lab, secondary]
  torque_noise_std_nm: 0.0001  # [N·m] moment noise NOT PUBLISHED, DERIVED from published figures (not invented, not measured): the lateral force noise × the vendor's moment/force resolution ratio (16/752 m) [ati, lab, secondary]
  force_resolution_n: 0.0  # [N] count step NOT PUBLISHED (finer than the noise); ATI's 1/16 N "resolution" is not a step [ati, secondary]
  torque_resolution_nm: 0.0  # [N·m] count step NOT PUBLISHED; ATI's 1/752 N·m "resolution" is not a step [ati, secondary]
  sample_rate_hz: 0.0  # [Hz] the lab's DAQ sampled at 2 kHz, faster than the 280 Hz loop: a fresh sample every tick [lab, secondary]
  force_drift_n_per_sqrt_s: 0.0069  # [N/√s] the lab's "up to 0.17 N over 10 min" taken as the 1σ of a random walk, 0.17/√600 (an upper bound read as typical: pessimistic) [lab, secondary]
  torque_drift_nm_per_sqrt_s: 0.0  # [N·m/√s] NOT PUBLISHED: no moment drift modelled
  lowpass_cutoff_hz: 0.0  # [Hz] the lab's 20 ms averages are its own processing, not the sensor's: no filter modelled
wrist:
  pose_repeatability_m: 0.00003  # [m] ± (3σ) the paper's robot (MELFA RV-5AS-D: ±0.03 mm), as in real-sensor.yaml; not a sensor figure
