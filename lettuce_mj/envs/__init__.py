"""Environments over the simulator: dm_env and Gymnasium."""
