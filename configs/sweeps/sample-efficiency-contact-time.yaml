# pih sweep configs/sweeps/sample-efficiency-contact-time.yaml: the sample-efficiency sweep
# (configs/sweeps/sample-efficiency.yaml) with every probe, of the training sets and of the
# evaluation episodes alike, stopped 50 ms after first contact (probe.stop_rule: contact_time;
# the contact time of gp-transient, results/TRANSIENT.md). It is the GP curve the RL study
# compares with, since the RL agents train on the same probe kind (results/RL.md). Writes
# runs/sweeps/sample-efficiency-contact-time/ (the cells; rerun to resume) and
# results/sample_efficiency_contact_time.json, results/SAMPLE_EFFICIENCY_CONTACT_TIME.md,
# results/fig_sample_efficiency_contact_time.png.
name: sample-efficiency-contact-time
config: null                  # the paper's parameters
set:
  contact.model: fast         # as the converged sweep and the RL runs
  approach.mode: hover
  probe.stop_rule: contact_time
  probe.contact_time_s: 0.05
grid:
  probes: [50, 100, 200, 400, 800, 1200]   # training-set sizes
  seed: [0, 1, 2]                          # collection, split and fit seed
policies: [gp-sign, gp-regression]
evaluate: {protocol: known-location, episodes: 100, seed: 1000}   # the same episodes per cell
results: results
