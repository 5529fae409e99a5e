"""The number format of the learner's matrix products, as one switch.

At the paper's batch of 8192 the GPU learner can set the pace of a training run (6.2-7.4
ms per eager fp32 update on an H200 or H100, docs/BENCHMARKS.md). TF32 tensor cores and bf16 autocast
(FastTD3's default) trade mantissa bits for speed; which one pays is measured with
`smpc2rl bench learner`: on an H100 they pay only with the update captured
as a CUDA graph (`training.cuda_graph`; eager, the casts cost more than they save). Only the updates run
under it: exploration, evaluation and export stay in fp32.

Neither pays where the hardware lacks it. A CPU without AVX512-BF16 or AMX (AVX2 only,
such as AMD Zen 3) runs bf16 autocast through reference kernels, an order of magnitude
slower than fp32 (`bench learner`, docs/BENCHMARKS.md). So training runs the
`effective_precision`: bf16 and tf32 fall back to fp32 where the device has no native
support (the trainer warns), and a preset written on one machine does not train many
times slower on another.
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
from typing import Literal

import torch

Precision = Literal["fp32", "tf32", "bf16"]


def _ampere_or_newer(device: torch.device) -> bool:
    return device.type == "cuda" and torch.cuda.get_device_capability(device) >= (8, 0)


def native_bf16(device: torch.device) -> bool:
    """Whether `device` multiplies bfloat16 in hardware (CUDA: Ampere and newer; CPU:
    AVX512-BF16 or AMX)."""
    if device.type == "cpu":
        return torch.cpu._is_avx512_bf16_supported() or torch.cpu._is_amx_tile_supported()
    return _ampere_or_newer(device)


def effective_precision(precision: Precision, device: torch.device) -> Precision:
    """The precision the learner runs on `device`: bf16 without native bf16 is fp32 (its
    autocast there is many times slower than fp32, see the module's note), and tf32
    without TF32 tensor cores (the CPU, CUDA before Ampere) is exactly fp32."""
    if precision == "bf16" and not native_bf16(device):
        return "fp32"
    if precision == "tf32" and not _ampere_or_newer(device):
        return "fp32"
    return precision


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
