# pih sweep configs/sweeps/contact-filter-rocking-rescan.yaml: contact-filter-rocking-rescan
# (the ramped policy with rocking probes, its filter searching the whole history again after
# each probe; results/CONTACT_FILTER.md, "the whole-history search") on the same rows, fits
# and 200 episodes as configs/sweeps/contact-filter.yaml. About twice the ramped policy's
# policy time per episode (the search re-reads the history from 32,000 prior draws). Writes
# runs/sweeps/contact-filter-rocking-rescan-table/ (rerun to resume) and
# results/contact_filter_rocking_rescan_table.json, results/CONTACT_FILTER_ROCKING_RESCAN_TABLE.md.
name: contact-filter-rocking-rescan-table
config: null
set:
  approach.mode: hover        # as the variants table: episodes start at rest at the hover pose
grid:
  preset: [null, tilted, grasp-shift, grasp-offset, grasp-random, soft-wrist, friction,
           real-sensor, tight-0.2, tight-0.2-chamfer, randomized]
  train: [randomized@cad]     # the randomized draws at the row's CAD geometry
  probes: [1200]              # probes of the fit
  seed: [0]
policies: [contact-filter-rocking-rescan]
evaluate: {protocol: known-location, episodes: 200, seed: 0}
results: results
