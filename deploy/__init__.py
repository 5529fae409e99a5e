"""Policy export, the deployment runtime loop and the sim-to-sim check. Not built yet: see issue 8."""
