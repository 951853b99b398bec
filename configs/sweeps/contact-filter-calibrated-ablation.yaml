# pih sweep configs/sweeps/contact-filter-calibrated-ablation.yaml
#     --out runs/sweeps/contact-filter-calibrated-table:
# what each input of contact-filter-calibrated (issue 20's policy) buys, on every row of the
# target: one wrench (the last probe's posterior alone, no pose); + pose (the contact height);
# + history (every probe of the episode); + the active choice of the next probe (with its
# divergence guard: the calibrated policy itself). The grasp's calibration across episodes is
# kept in all four. Same fits (randomized@cad) and episodes as contact-filter-calibrated.yaml:
# sharing its folder (that spec's default, and pih variants' for its filter column) reuses its
# fits. 20 episodes per cell (the full policy's are the first 20 of its 200-episode rows):
# 37 min on one core (the cores shared), 2026-12-24.
name: contact-filter-calibrated-ablation
config: null
set:
  approach.mode: hover
grid:
  preset: [null, tilted, grasp-shift, grasp-offset, grasp-random, soft-wrist, friction,
           real-sensor, tight-0.2, tight-0.2-chamfer, randomized]
  train: [randomized@cad]
  probes: [1200]
  seed: [0]
policies: [contact-filter-calibrated-one-wrench, contact-filter-calibrated-pose,
           contact-filter-calibrated-history, contact-filter-calibrated]
evaluate: {protocol: known-location, episodes: 20, seed: 0}
results: results
