"""Results: the sweep report, its statistics and figures."""
