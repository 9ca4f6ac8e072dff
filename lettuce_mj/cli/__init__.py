"""The lettuce-mj command line: one module per command group, assembled in main."""
