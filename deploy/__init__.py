"""Deployment: policy export (built); the runtime loop and the sim-to-sim check (issue 8, not built)."""
