"""Image datasets: scans to Zarr stores, the store, replay of a store, export."""
