"""Reproductions of the paper's figures on the simulated cell."""
