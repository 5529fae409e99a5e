"""The SMPC workbench: planner, preset schema, collection and exports, the pipeline and
its background jobs, experiments, benches, the web page and the CLI."""
