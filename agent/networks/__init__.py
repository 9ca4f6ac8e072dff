"""The networks: the CAE and its training, the forward/inverse models, the fused fit path."""
