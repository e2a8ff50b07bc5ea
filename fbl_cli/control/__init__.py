"""Closed-loop control of the six-bar: plant, controllers, estimation, reduction, the sampled loop, bounds, `fbl control`."""
