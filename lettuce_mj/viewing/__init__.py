"""Viewing in rerun: the recording sink, the scene's entities, recordings."""
