"""The SMPC planner: spline controls, sampling and rollouts on M x K tiles, the update
rules (`optimizers/`), the one assembly of plant, sample worlds and planner, and the headless
loop that runs it (the page's live planner, `workbench.ui.live`, builds on the same assembly)."""
