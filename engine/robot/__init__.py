"""The robot: its models (nominal and true), the simulated FANUC controller and the TriCal."""
