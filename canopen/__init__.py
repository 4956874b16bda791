"""Mobile Robot Studio: canopen."""
