"""The number format of the learner's matrix products, as one switch.

At the paper's batch of 8192 the GPU learner can set the pace of a training run (6.2-7.4
ms per eager fp32 update on an H200 or H100, docs/BENCHMARKS.md). TF32 tensor cores and bf16 autocast
(FastTD3's default) trade mantissa bits for speed; which one pays is measured with
`smpc2rl bench learner`, not assumed: on an H100 they pay only with the update captured
as a CUDA graph (`training.cuda_graph`; eager, the casts cost more than they save). Only the updates run
under it: exploration, evaluation and export stay in fp32.
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
from typing import Literal

import torch

Precision = Literal["fp32", "tf32", "bf16"]


@contextmanager
def learner_precision(precision: Precision, device: torch.device, cache: bool = True) -> Iterator[None]:
    """fp32: exact. tf32: TF32 matmuls on CUDA (the CPU has none, so it is fp32 there).
    bf16: autocast to bfloat16 on either device; the losses and the critic's bound are
    computed in fp32 by the networks themselves. `cache=False` recasts the weights at
    every use, as a captured CUDA graph must (its replays see new weights)."""
    if precision == "bf16":
        with torch.autocast(device.type, dtype=torch.bfloat16, cache_enabled=cache):
            yield
    elif precision == "tf32" and device.type == "cuda":
        previous = torch.backends.cuda.matmul.allow_tf32
        torch.backends.cuda.matmul.allow_tf32 = True
        try:
            yield
        finally:
            torch.backends.cuda.matmul.allow_tf32 = previous
    else:
        yield
