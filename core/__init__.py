"""Mobile Robot Studio: core."""
