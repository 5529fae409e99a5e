"""The TD3 update replayed as captured CUDA graphs (`training.cuda_graph`).

Eagerly, one update at the paper's batch is a few hundred small kernels, each launched
from Python, and more in bf16 (the casts); the launches, not the arithmetic, bound it. A
graph launches them all at once (`bench learner`, docs/BENCHMARKS.md).
What varies between updates is captured as separate graphs, one per (expert mixing on,
actor step): four at most, each recorded on its first use. The first update of each
combination runs eagerly, on a side stream, which also creates the optimizers' state and
cuBLAS's workspaces that a capture may not allocate; every later one is a replay. A
replay reads the weights, optimizer state, normaliser statistics and replay buffers in
place, draws its batch from the buffers' current counts on the GPU, and leaves its
losses in the same output tensors each time.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import torch

if TYPE_CHECKING:
    from rl.agent import TD3Agent


class CapturedUpdates:
    def __init__(self, agent: TD3Agent) -> None:
        self.agent = agent
        self.graphs: dict[tuple[bool, bool], tuple[torch.cuda.CUDAGraph, dict[str, torch.Tensor]]] = {}

    def run(self, mixing: bool, actor_step: bool) -> dict[str, torch.Tensor]:
        key = (mixing, actor_step)
        if key in self.graphs:
            graph, outputs = self.graphs[key]
            graph.replay()
            return outputs
        metrics = self._warm_up(mixing, actor_step)
        graph = torch.cuda.CUDAGraph()
        with torch.cuda.graph(graph, capture_error_mode="thread_local"):
            outputs = self.agent.update_step(mixing, actor_step, in_graph=True)
        self.graphs[key] = (graph, outputs)
        return metrics

    def _warm_up(self, mixing: bool, actor_step: bool) -> dict[str, torch.Tensor]:
        """One real update, eager but drawn as the graph draws, on a side stream (as
        PyTorch asks before a capture)."""
        side = torch.cuda.Stream(device=self.agent.device)
        side.wait_stream(torch.cuda.current_stream(self.agent.device))
        with torch.cuda.stream(side):
            metrics = self.agent.update_step(mixing, actor_step, in_graph=True)
        torch.cuda.current_stream(self.agent.device).wait_stream(side)
        return metrics
