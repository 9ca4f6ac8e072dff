"""Runs: configuration, inputs from the simulator, checkpoints, provenance, sweeps."""
