"""Sweeps over patterns and study fields: the grid, one configuration, executors, the resumable run, the ranking."""
