"""Diagnosis of a calibrated model: which omitted effects could explain what it misses.

:mod:`potatodem.diagnosis.catalogue` lists the candidate effects (contact physics, set-up
and measurement causes), :mod:`potatodem.diagnosis.tracks` extracts the observables that
recordings and simulations share (impact and rebound speeds from parabola fits to flights).
"""

from __future__ import annotations

from potatodem.diagnosis.catalogue import CATALOGUE, Effect, Parameter, catalogue_text, get_effect

__all__ = ["CATALOGUE", "Effect", "Parameter", "catalogue_text", "get_effect"]
