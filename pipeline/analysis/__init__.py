"""Analysis: fits and scene computations on a dataset (never runs a simulation)."""
