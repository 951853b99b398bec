# pih sweep configs/sweeps/panda-smoke.yaml: a toy sweep on the arm (issue 22), to check that
# the sweep engine runs on --config panda (29 s on this machine); not a study
name: panda-smoke
config: panda
set:
  approach.mode: hover        # episodes start at the hover pose
grid:
  probes: [40]                # training-set size
  seed: [0]
policies: [gp-sign, gp-regression]
evaluate: {protocol: moving-hole, episodes: 3, seed: 1000}
