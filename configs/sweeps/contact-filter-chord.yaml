# pih sweep configs/sweeps/contact-filter-chord.yaml: contact-filter-chord (the rocking-rescan
# policy reading a crossing contact's support anywhere on the chord across the hole's edge;
# results/CONTACT_FILTER.md, "the chord contact") on the same rows, fits and 200 episodes as
# configs/sweeps/contact-filter.yaml. About 3-5 s of policy time an episode on one core, 2-3 h
# for the 11 rows on 2 cores. Writes runs/sweeps/contact-filter-chord-table/ (rerun to resume)
# and results/contact_filter_chord_table.json, results/CONTACT_FILTER_CHORD_TABLE.md.
name: contact-filter-chord-table
config: null
set:
  approach.mode: hover        # as the variants table: episodes start at rest at the hover pose
grid:
  preset: [null, tilted, grasp-shift, grasp-offset, grasp-random, soft-wrist, friction,
           real-sensor, tight-0.2, tight-0.2-chamfer, randomized]
  train: [randomized@cad]     # the randomized draws at the row's CAD geometry
  probes: [1200]              # probes of the fit
  seed: [0]
policies: [contact-filter-chord]
evaluate: {protocol: known-location, episodes: 200, seed: 0}
results: results
