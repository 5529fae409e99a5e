"""The SMPC planner: spline controls, sampling and rollouts on M x K tiles, the update
rules, and the loops that run it (headless episodes, the page's live planner)."""
