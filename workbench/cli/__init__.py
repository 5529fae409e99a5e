"""The `smpc2rl` command line: one module per command group."""
