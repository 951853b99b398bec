# pih sweep configs/sweeps/contact-filter-calibrated-ablation.yaml --out runs/sweeps/variants-filter:
# what each input of contact-filter-calibrated (issue 20's policy) buys, on every row of the
# target: one wrench (the last probe's posterior alone, no pose); + pose (the contact height);
# + history (every probe of the episode); + the active choice of the next probe (with its
# divergence guard: the calibrated policy itself). The grasp's calibration across episodes is
# kept in all four. Same fits (randomized@cad) and episodes as contact-filter-calibrated.yaml:
# sharing its --out folder (the one pih variants uses) reuses its fits. 20 episodes per cell
# (the first 20 of the 200-episode rows), about 1 h on 2 cores.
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
