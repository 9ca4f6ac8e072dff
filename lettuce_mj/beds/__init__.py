"""Plant beds: procedural plants, layouts and their generators, bed building and export."""
