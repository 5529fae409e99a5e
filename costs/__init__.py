"""Dense SMPC cost terms and per-task cost models (weights with bounds). Not built yet: see issue 4."""
