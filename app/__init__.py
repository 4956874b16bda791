"""Mobile Robot Studio: app."""
