"""Geometry core: camera model, rays on the deck, DLT calibration, pose solvers."""
