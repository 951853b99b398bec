# pih sweep configs/sweeps/contact-filter-cautious.yaml: contact-filter-cautious (the contact
# filter with the plausible-set guard at 2 %, half and ring steps, re-check restarts and the
# chosen move pulled back until it passes the full check; results/CONTACT_FILTER.md) on the
# same rows, fits and 200 episodes as configs/sweeps/contact-filter.yaml. Writes
# runs/sweeps/contact-filter-cautious-table/ (rerun to resume) and
# results/contact_filter_cautious_table.json, results/CONTACT_FILTER_CAUTIOUS_TABLE.md.
name: contact-filter-cautious-table
config: null
set:
  approach.mode: hover        # as the variants table: episodes start at rest at the hover pose
grid:
  preset: [null, tilted, grasp-shift, grasp-offset, grasp-random, soft-wrist, friction,
           real-sensor, tight-0.2, tight-0.2-chamfer, randomized]
  train: [randomized@cad]     # the randomized draws at the row's CAD geometry
  probes: [1200]              # probes of the fit
  seed: [0]
policies: [contact-filter-cautious]
evaluate: {protocol: known-location, episodes: 200, seed: 0}
results: results
