"""Regressions, inversions and (later) designs of experiments."""
