# pih sweep configs/sweeps/contact-filter-calibrated.yaml: contact-filter-calibrated (the chord
# policy with its readings' spreads widened by half and, on a cell that does not re-grasp between
# episodes, the grasp calibrated across them; results/CONTACT_FILTER.md) on the same rows, fits
# and 200 episodes as configs/sweeps/contact-filter.yaml. Each cell's episodes run in order (the
# calibration carries from one to the next). About 1-8 s an episode on one core, 1.5-2 h for the
# 11 rows on 2 cores. Writes runs/sweeps/contact-filter-calibrated-table/ (rerun to resume) and
# results/contact_filter_calibrated_table.json, results/CONTACT_FILTER_CALIBRATED_TABLE.md.
name: contact-filter-calibrated-table
config: null
set:
  approach.mode: hover        # as the variants table: episodes start at rest at the hover pose
grid:
  preset: [null, tilted, grasp-shift, grasp-offset, grasp-random, soft-wrist, friction,
           real-sensor, tight-0.2, tight-0.2-chamfer, randomized]
  train: [randomized@cad]     # the randomized draws at the row's CAD geometry
  probes: [1200]              # probes of the fit
  seed: [0]
policies: [contact-filter-calibrated]
evaluate: {protocol: known-location, episodes: 200, seed: 0}
results: results
