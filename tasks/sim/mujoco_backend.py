"""Classic MuJoCo on the CPU: the embedded default backend.

Built on `mujoco.batch.Batch` (MuJoCo 4), which keeps each world as one
`mjSTATE_INTEGRATION` row and steps the rows on a thread pool, bit-identical to a
loop over `mj_step`. It is the thread-pooled successor of `mujoco.rollout` and suits
this seam better: rollouts restart each call from a state without the solver warm
start (so stepping in chunks would change the trajectory), while a Batch row carries
the warm start and the controls, and its fields bind as live arrays. The torch
tensors below are zero-copy views of those arrays.
"""

from __future__ import annotations

import os
import warnings
from collections.abc import Callable

import mujoco
import numpy as np
import torch
from mujoco import batch as mjbatch

from tasks.sim.base import PER_WORLD_FIELDS, Result, Simulator, Worlds

_OVERFLOW_WARNINGS = [int(w) for w in (mujoco.mjtWarning.mjWARN_CONTACTFULL, mujoco.mjtWarning.mjWARN_CNSTRFULL)]
# MuJoCo resets a world whose state went bad to its default pose and only warns: without
# these the world would carry on from a teleport, with finite numbers that hide it.
_UNSTABLE_WARNINGS = [
    int(w)
    for w in (mujoco.mjtWarning.mjWARN_BADQPOS, mujoco.mjtWarning.mjWARN_BADQVEL, mujoco.mjtWarning.mjWARN_BADQACC)
]


def _view(array: np.ndarray) -> torch.Tensor:
    """A torch view of a bound Batch field; output fields are flagged read-only."""
    if not array.flags.writeable:
        array.flags.writeable = True  # torch needs it; we never write outputs through it
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        return torch.from_numpy(array)


class MujocoSimulator(Simulator):
    backend = "mujoco"

    def __init__(
        self, model: mujoco.MjModel, nworld: int, nthread: int | None = None, compile_fused: bool = False
    ) -> None:
        """`compile_fused`: `fused` compiles the step parts it is given (see there)."""
        super().__init__(model, nworld)
        if nthread is None:
            nthread = os.cpu_count() or 1
        if nthread < 1:
            raise ValueError(f"nthread={nthread} must be >= 1")
        self.nthread = nthread
        self.compile_fused = compile_fused
        self.device = torch.device("cpu")
        self.dtype = torch.float64
        self._batch = mjbatch.Batch(model, nworld, nthread=nthread)
        self._state = _view(self._batch.state)
        self.time = _view(self._batch.bind("time"))
        self.qpos = _view(self._batch.bind("qpos"))
        self.qvel = _view(self._batch.bind("qvel"))
        self.ctrl = _view(self._batch.bind("ctrl"))
        self.sensordata = _view(self._batch.bind("sensordata"))
        self.model_fields = {name: _view(self._batch.expand(name)) for name in PER_WORLD_FIELDS}
        self._overflowed = torch.zeros(nworld, dtype=torch.bool)
        self._unstable = torch.zeros(nworld, dtype=torch.bool)
        self._warnings_seen = self._batch.warning[:, :, 1].copy()
        self.reset()

    def get_state(self, worlds: Worlds = None) -> torch.Tensor:
        return self._state[self.indices(worlds)].clone()

    def set_state(self, states: torch.Tensor, worlds: Worlds = None) -> None:
        index = self.indices(worlds)
        states = torch.as_tensor(states, dtype=self.dtype).reshape(index.numel(), self.layout.size)
        self._state[index] = states

    def step(self, nsubsteps: int = 1) -> None:
        if nsubsteps < 1:
            raise ValueError(f"nsubsteps={nsubsteps} must be >= 1")
        self._batch.step(nstep=nsubsteps)
        self._note_warnings()

    def fused(self, work: Callable[..., Result]) -> Callable[..., Result]:
        """`work` compiled where asked (`compile_fused`). On the host a control step's
        torch part costs mostly the dispatch of a few hundred small tensor operations, not
        their arithmetic: `torch.compile` (inductor, the machine's C++ compiler) fuses them
        into a few C++ loops. Dynamic shapes, so one compilation serves any world count (the
        page's adaptive K, tune's trials), after one recompilation: the step reads the
        world count as a Python int (`Env.nworld`), which is specialised at first, so the
        second count seen recompiles once with it dynamic. The first call runs eagerly, so
        that what a step makes on its first call (`Env.sensor_sums`'s index) exists before
        it is traced, as before a CUDA graph is recorded; the second compiles (tens of
        seconds; seconds from inductor's on-disk cache on later runs)."""
        if not self.compile_fused:
            return work
        compiled = torch.compile(work, dynamic=True, fullgraph=True)
        ran_eagerly = False

        def run(*args: object, **kwargs: object) -> Result:
            nonlocal ran_eagerly
            if ran_eagerly:
                return compiled(*args, **kwargs)
            ran_eagerly = True
            return work(*args, **kwargs)

        return run

    def forward(self) -> None:
        self._batch.forward()
        self._note_warnings()

    def refresh_constants(self) -> None:
        self._batch.set_const()

    def synchronize(self) -> None:
        pass  # Batch calls return when the work is done

    def _note_warnings(self) -> None:
        """Flag the worlds whose warning counters rose: the counters live in each world's
        data and survive `set_state`, so only a rise since the last look is news."""
        counts = self._batch.warning[:, :, 1]
        raised = torch.from_numpy(counts > self._warnings_seen)
        self._warnings_seen = counts.copy()
        self._overflowed |= raised[:, _OVERFLOW_WARNINGS].any(dim=1)
        self._unstable |= raised[:, _UNSTABLE_WARNINGS].any(dim=1)

    def overflow(self) -> torch.Tensor:
        return self._overflowed.clone()

    def unstable(self) -> torch.Tensor:
        return self._unstable.clone()

    def clear_overflow(self, worlds: Worlds = None) -> None:
        index = self.indices(worlds)
        self._overflowed[index] = False
        self._unstable[index] = False

    def _overflow_hint(self) -> str:
        return "MuJoCo's arena is full: raise the model's <size memory=...>"
