"""mujoco_warp: the fast path, on CUDA (or warp's CPU device, for tests).

Warp arrays are exposed to torch with `wp.to_torch`, which shares memory, so torch code
reads and writes the simulation state in place. `step(n)` replays a captured graph of
n `mjw.step` calls (one graph per n, captured on first use) on the simulator's own CUDA
stream (`stream`), ordered after and before the caller's torch stream. `capture(work)`
records a whole control step, torch code and physics alike, into one CUDA graph on that
stream: warp joins torch's capture as an external one, so the two share one graph.

Warp keeps one current stream per device for the whole process (what `ScopedStream`
sets and a capture reads), so two threads driving two simulators (the page's executor
and planner) would launch onto, and capture from, each other's stream. `_WARP_WORK`
makes each stream-scoped block of warp work, and each capture, one at a time.
"""

from __future__ import annotations

import threading
from collections.abc import Callable

import mujoco
import mujoco_warp as mjw
import torch
import warp as wp

from tasks.sim.base import PER_WORLD_FIELDS, Result, Simulator, Worlds
from tasks.sim.buffers import BufferSizes, buffer_sizes

# Overflow bits that mean dropped contacts or constraints; solver iteration limits
# (ITERATIONS, LS_ITERATIONS) are not buffer overflows and are not reported here.
_BUFFER_OVERFLOW_MASK = int(mjw.OverflowType.ALL) & ~int(mjw.OverflowType.ITERATIONS | mjw.OverflowType.LS_ITERATIONS)
_UNSUPPORTED = ("history", "plugin_state", "plastic")
# What set_const recomputes from PER_WORLD_FIELDS; per world too, so each world keeps its own.
_DERIVED_FIELDS = ("body_subtreemass", "body_invweight0", "dof_invweight0", "geom_aabb", "geom_rbound")
# One block of stream-scoped warp work at a time in the process (see the module docstring).
_WARP_WORK = threading.RLock()


def default_device() -> str:
    return "cuda:0" if wp.is_cuda_available() else "cpu"


class WarpSimulator(Simulator):
    backend = "warp"

    def __init__(
        self,
        model: mujoco.MjModel,
        nworld: int,
        device: str | None = None,
        sizes: BufferSizes | None = None,
    ) -> None:
        super().__init__(model, nworld)
        for name in _UNSUPPORTED:
            if self.layout.width(name):
                raise ValueError(f"warp backend: scenes with {name} state are not supported")
        wp.config.quiet = True  # no start-up banner; warnings and errors still show
        wp.config.log_level = wp.LOG_WARNING  # no per-kernel compile timings
        wp.init()
        self._wp_device = wp.get_device(device or default_device())
        cuda = self._wp_device.is_cuda
        self.device = torch.device(f"cuda:{self._wp_device.ordinal}" if cuda else "cpu")
        self.stream = torch.cuda.Stream(device=self.device) if cuda else None
        self._wp_stream = wp.stream_from_torch(self.stream) if cuda else None
        self.dtype = torch.float32
        self.sizes = sizes or buffer_sizes(model)
        data = mujoco.MjData(model)  # no contacts yet: put_data checks them against nconmax
        with wp.ScopedDevice(self._wp_device):
            self._m = mjw.put_model(model, batch_sizes=dict.fromkeys(PER_WORLD_FIELDS + _DERIVED_FIELDS, nworld))
            self._m.opt.warn_overflow = 0  # we report overflows ourselves, per world
            self._d = mjw.put_data(model, data, nworld=nworld, nconmax=self.sizes.nconmax, njmax=self.sizes.njmax)
        self._fields = {
            name: self._torch_view(name) for name, _ in self.layout.slices.items() if self.layout.width(name)
        }
        self.time = wp.to_torch(self._d.time)
        self.qpos = wp.to_torch(self._d.qpos)
        self.qvel = wp.to_torch(self._d.qvel)
        self.ctrl = wp.to_torch(self._d.ctrl)
        self.sensordata = wp.to_torch(self._d.sensordata)
        self._overflow_flags = wp.to_torch(self._d.overflow)
        self.model_fields = {name: wp.to_torch(getattr(self._m, name)) for name in PER_WORLD_FIELDS}
        self._graphs: dict[int, wp.Graph] = {}
        self._recording = False  # inside capture(): step() launches kernels into torch's graph
        self.reset()

    def _torch_view(self, name: str) -> torch.Tensor:
        """(nworld, width) torch view of one state component (eq_active stays bool)."""
        return wp.to_torch(getattr(self._d, name)).reshape(self.nworld, -1)

    def _on_sim_stream(self, work: Callable[[], None]) -> None:
        """Run warp work on the simulator's own CUDA stream, ordered after and before the
        caller's torch stream. Warp cannot capture on torch's default (legacy) stream,
        hence a stream of our own; torch code that runs inside `torch.cuda.stream(sim.stream)`
        shares it, and the waits below become no-ops."""
        if not self._wp_device.is_cuda:
            with wp.ScopedDevice(self._wp_device):
                work()
            return
        caller = torch.cuda.current_stream(self.device)
        with _WARP_WORK:
            self.stream.wait_stream(caller)
            with wp.ScopedDevice(self._wp_device), wp.ScopedStream(self._wp_stream), torch.cuda.stream(self.stream):
                work()
            caller.wait_stream(self.stream)

    def get_state(self, worlds: Worlds = None) -> torch.Tensor:
        index = self.indices(worlds)
        row = torch.zeros(index.numel(), self.layout.size, dtype=self.dtype, device=self.device)
        for name, view in self._fields.items():
            row[:, self.layout.slices[name]] = view[index].to(self.dtype)
        return row

    def set_state(self, states: torch.Tensor, worlds: Worlds = None) -> None:
        index = self.indices(worlds)
        states = torch.as_tensor(states, device=self.device).reshape(index.numel(), self.layout.size)
        for name, view in self._fields.items():
            view[index] = states[:, self.layout.slices[name]].to(view.dtype)

    def broadcast(self, source: Worlds, destination: Worlds) -> None:
        # Component by component on the device: no state row is assembled.
        src, dst = self.broadcast_pairs(source, destination)
        for view in self._fields.values():
            view[dst] = view[src]

    def _launch_steps(self, nsubsteps: int) -> None:
        for _ in range(nsubsteps):
            mjw.step(self._m, self._d)

    def _graph(self, nsubsteps: int) -> wp.Graph:
        if nsubsteps not in self._graphs:
            # The first launch compiles mujoco_warp's kernels, which cannot happen inside
            # a capture; run it, then put the state back.
            saved = self.get_state()
            self._on_sim_stream(lambda: self._launch_steps(1))
            self.set_state(saved)

            def capture() -> None:
                with wp.ScopedCapture(device=self._wp_device, stream=self._wp_stream) as scope:
                    self._launch_steps(nsubsteps)
                self._graphs[nsubsteps] = scope.graph

            self._on_sim_stream(capture)
        return self._graphs[nsubsteps]

    def step(self, nsubsteps: int = 1) -> None:
        if nsubsteps < 1:
            raise ValueError(f"nsubsteps={nsubsteps} must be >= 1")
        if self._recording:
            self._launch_steps(nsubsteps)
            return
        graph = self._graph(nsubsteps)
        self._on_sim_stream(lambda: wp.capture_launch(graph))

    def capture(self, work: Callable[[], Result]) -> Callable[[], Result]:
        if not self._wp_device.is_cuda:
            return work
        # Two eager runs first: they compile warp's kernels and settle torch's lazy state
        # (cuBLAS handles, allocator pools), neither of which may happen inside a capture.
        for _ in range(2):
            self._on_sim_stream(work)
        self.synchronize()
        graph = torch.cuda.CUDAGraph()
        self._recording = True
        try:
            with (
                _WARP_WORK,
                wp.ScopedDevice(self._wp_device),
                wp.ScopedStream(self._wp_stream),
                torch.cuda.graph(graph, stream=self.stream, capture_error_mode="thread_local"),
            ):
                mode = wp.CaptureMode.THREAD_LOCAL
                wp.capture_begin(device=self._wp_device, stream=self._wp_stream, external=True, capture_mode=mode)
                try:
                    outputs = work()
                finally:
                    wp.capture_end(device=self._wp_device, stream=self._wp_stream)
        finally:
            self._recording = False

        def replay() -> Result:
            graph.replay()  # on the caller's current stream, so ordered with its torch work
            return outputs

        return replay

    def forward(self) -> None:
        self._on_sim_stream(lambda: mjw.forward(self._m, self._d))

    def refresh_constants(self) -> None:
        self._on_sim_stream(lambda: mjw.set_const(self._m, self._d))

    def synchronize(self) -> None:
        wp.synchronize_device(self._wp_device)

    def overflow(self) -> torch.Tensor:
        return (self._overflow_flags & _BUFFER_OVERFLOW_MASK) != 0

    def clear_overflow(self, worlds: Worlds = None) -> None:
        self._overflow_flags[self.indices(worlds)] = 0

    def _overflow_hint(self) -> str:
        return (
            f"buffers hold nconmax={self.sizes.nconmax} contacts and njmax={self.sizes.njmax} rows "
            "per world; pass larger BufferSizes"
        )
