# Evaluation protocols of `pih evaluate` (paper, "Performance of the ML-based Controller").
# SI units; each key's comment gives its unit. The paper does not give its camera's error
# numbers, only that the error was biased in one direction: the bias and noise here are ours.
known_location_episodes: 80  # count, paper: 80 trials with error U[-R, R]^2 at the known hole
moving_hole_episodes: 50  # count, paper: 50 hole positions
region_x_m: 0.12  # m, width of the region the hole is moved in (paper: 12 cm)
region_y_m: 0.10  # m, depth of that region (paper: 10 cm)
camera_bias_m: [0.004, -0.003]  # m, systematic camera error on x and y
camera_noise_std_m: 0.0015  # m, random camera error per axis (Gaussian std)
