"""Deployment: policy export, the fixed-rate runtime loop with its robot seams; the sim-to-sim check is issue 8."""
