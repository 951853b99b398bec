# pih sweep configs/sweeps/contact-filter-ramped.yaml: contact-filter-ramped (contact-filter-
# cautious with the guard loosened as the probes run out: 2 % of the plausible set for the
# first probes, rising to 25 % for the last; results/CONTACT_FILTER.md) on the
# same rows, fits and 200 episodes as configs/sweeps/contact-filter.yaml. Writes
# runs/sweeps/contact-filter-ramped-table/ (rerun to resume) and
# results/contact_filter_ramped_table.json, results/CONTACT_FILTER_RAMPED_TABLE.md.
name: contact-filter-ramped-table
config: null
set:
  approach.mode: hover        # as the variants table: episodes start at rest at the hover pose
grid:
  preset: [null, tilted, grasp-shift, grasp-offset, grasp-random, soft-wrist, friction,
           real-sensor, tight-0.2, tight-0.2-chamfer, randomized]
  train: [randomized@cad]     # the randomized draws at the row's CAD geometry
  probes: [1200]              # probes of the fit
  seed: [0]
policies: [contact-filter-ramped]
evaluate: {protocol: known-location, episodes: 200, seed: 0}
results: results
