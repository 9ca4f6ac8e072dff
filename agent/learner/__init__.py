"""The learner: the loop, interest model, memory, goals, metrics, and the simulator protocol."""
