"""Benchmarks (``dpc bench …``): speed and accuracy targets, never timed tests."""
