"""The world: simulator backends, robots with their frozen low-level controllers, objects, tasks."""
