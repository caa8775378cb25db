"""Calibration workflows: each chains runs, fits and checks into one result."""
