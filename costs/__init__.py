"""Dense SMPC cost terms (norms, shared residuals) and per-task cost models whose weights carry their bounds."""
