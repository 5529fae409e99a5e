"""Deployment: policy export, the fixed-rate runtime loop with its robot seams, and the sim-to-sim check."""
