"""pybullet world, TOROBO-like humanoid, parameterised action library, trial runner and sim node."""
