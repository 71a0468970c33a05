"""The simulated cell: clock, world stepping, and the simulated robot link and tracker stream."""
