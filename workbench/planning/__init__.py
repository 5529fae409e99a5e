"""The SMPC planner: spline controls, sampling and rollouts on M x K tiles, the update
rules (`optimizers/`), the one assembly of plant, sample worlds and planner, and the loops
that run it (headless episodes, the page's live planner)."""
