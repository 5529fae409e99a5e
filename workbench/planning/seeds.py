"""The seeds one run seed gives the parts of a run, and the strides that make more of them.

A run's `seed` seeds its plant (and its planner's sampling noise); the worlds it builds
beside the plant take small fixed offsets of it, so each draws a stream of its own. A run
that needs many independent seeds (a resumed collection, each trial of a weight search,
each worker of a parallel collection) steps by a large prime stride instead: its derived
seeds then stay far from the small seeds and offsets people pick, so two runs started
with nearby seeds do not end up replaying one another's episodes.
"""

from __future__ import annotations

ROLLOUT_SEED_OFFSET = 1  # the planner's sample worlds
PREDICTOR_SEED_OFFSET = 2  # the live planner's one-world predictor
HANDOVER_SEED_OFFSET = 3  # where a recovery collection's policy hands over (`collection.handover`)

# A resumed collection's seed is seed + SEED_STRIDE x (shards already stored), so it draws
# new episodes; a weight search's trial n samples with seed x SEED_STRIDE + n.
SEED_STRIDE = 1_000_003

# Worker i of a parallel collection runs with seed + i x WORKER_SEED_STRIDE: another prime,
# so a worker's resumed seeds (SEED_STRIDE steps) do not meet the next worker's.
WORKER_SEED_STRIDE = 7_000_003
