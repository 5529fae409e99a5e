"""`smpc2rl bench ...`: the measurements whose results live in docs/BENCHMARKS.md."""
