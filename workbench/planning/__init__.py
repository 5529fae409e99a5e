"""The SMPC planner: spline controls, sampling and rollouts on M x K tiles, the update
rules (`optimizers/`), the one assembly of plant, sample worlds and planner, the headless
loop that runs it (`loop`), and the live session behind the page (`live`: the plant at
real time, replans as fast as they come, adaptive K, snapshots), which the page only draws."""
