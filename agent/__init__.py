"""agent: the curiosity-driven learner (CAE, forward/inverse models, interest model, memory)."""

__version__ = "0.1.0"
