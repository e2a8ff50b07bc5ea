"""Studies of one configuration: inverse and forward dynamics, trim, modes, metrics, motor sizing, coordinate history."""
