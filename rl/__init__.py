"""Sparse-reward offline-to-online TD3: networks (bounded critic), buffers, the agent, the trainer and evaluation.

It trains on a task's environments with an SMPC dataset's transitions mixed in; its
checkpoints are what `deploy` exports.
"""
