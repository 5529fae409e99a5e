"""The SMPC workbench: planner, collection, dataset I/O, web app, background jobs and the CLI."""
