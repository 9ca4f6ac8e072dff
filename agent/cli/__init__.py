"""The lettuce-agent command line: assembled in main, the sweep commands in sweep."""
