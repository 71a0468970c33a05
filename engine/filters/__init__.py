"""Filters of the tracker's pose measurements."""

from engine.filters.rms import rms_value

__all__ = ["rms_value"]
