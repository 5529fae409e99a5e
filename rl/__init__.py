"""Sparse-reward offline-to-online TD3. Not built yet: see issue 6."""
