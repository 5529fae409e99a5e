"""Experiments over many runs: the cost-weight search (`smpc2rl tune`) and the paper's
ablations (`smpc2rl ablate`)."""
