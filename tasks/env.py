"""A task running on a simulator: the batched environment the planner and the learner use.

`Env` owns the simulator, the robot's controller (command + policy memory) and the
per-world episode bookkeeping (goal, step count, object parameter scales). One call of
`step(action)` is one 50 Hz high-level step: the delta action moves the command, the
frozen policy turns it into targets, physics runs its substeps, and the task judges the
result. `step` never resets a world by itself: the caller decides (the planner's sample
worlds must not restart), and gets the last observation of a finished episode intact.
`get_state`/`set_state` cover everything that makes a world continue identically, which
is what tiling broadcasts.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, fields

import mujoco
import torch

from tasks.base import Task
from tasks.robots.base import CONTROL_DT
from tasks.sim import Backend, Simulator, Worlds, make_simulator

_OBJECT_FIELDS = ("body_mass", "body_inertia", "geom_size", "geom_friction")


@dataclass(frozen=True)
class StepResult:
    actor_obs: torch.Tensor | None
    critic_obs: torch.Tensor | None
    reward: torch.Tensor
    success: torch.Tensor
    terminated: torch.Tensor
    """Success or crash: the episode's last transition has no future (its target is r)."""
    truncated: torch.Tensor
    """The time limit ran out: the episode stops, but the state had a future."""
    crashed: torch.Tensor
    contact_mode: torch.Tensor

    def clone(self) -> StepResult:
        """A copy whose tensors outlive the next replay of a captured step (which reuses
        its output tensors)."""
        values = {f.name: getattr(self, f.name) for f in fields(self)}
        return StepResult(**{name: None if value is None else value.clone() for name, value in values.items()})


class Env:
    def __init__(
        self,
        task: Task,
        backend: Backend = "mujoco",
        nworld: int = 1,
        seed: int = 0,
        *,
        nthread: int | None = None,
        device: str | None = None,
        model: mujoco.MjModel | None = None,
        physics_substeps: int | None = None,
        compile_fused: bool = False,
    ) -> None:
        """`physics_substeps`: physics steps per 50 Hz control step, the robot's own by
        default; fewer make a coarser, cheaper model (a planner's sample worlds), and then
        `model`'s timestep must be CONTROL_DT / physics_substeps. `compile_fused`
        (mujoco): the step parts `Simulator.fused` is given are compiled (`fused_step`, the
        planner's control step)."""
        self.task = task
        self.model = model if model is not None else task.build_model()
        self.physics_substeps = physics_substeps or task.robot.physics_substeps
        control_dt = self.model.opt.timestep * self.physics_substeps
        if abs(control_dt - CONTROL_DT) > 1e-9:
            raise ValueError(
                f"physics_substeps={self.physics_substeps} with timestep {self.model.opt.timestep} s makes a "
                f"{control_dt} s control step; it must be {CONTROL_DT} s (timestep = CONTROL_DT / physics_substeps)"
            )
        self.sim: Simulator = make_simulator(
            self.model, backend, nworld, nthread=nthread, device=device, compile_fused=compile_fused
        )
        self.nworld = nworld
        self.device = self.sim.device
        self.controller = task.robot.controller(self.model, nworld, self.device)
        self.generator = torch.Generator().manual_seed(seed)
        if self.device.type == "cuda":
            # Observation noise on CUDA comes from CUDA's default generator (no host copy, and
            # safe inside a captured graph); seeded here, so a program's seeds fix it.
            torch.cuda.manual_seed(seed)
        self.goal = torch.zeros(nworld, 3, device=self.device)
        self.steps = torch.zeros(nworld, dtype=torch.long, device=self.device)
        self.scales = torch.ones(nworld, 3, device=self.device)  # mass, size, friction
        # Deployment randomisation (`DeploymentRandomization`): per world, how many cycles
        # old its actor observation is and its noise factor; the last observations.
        self.latency = torch.zeros(nworld, dtype=torch.long, device=self.device)
        self.noise_scale = torch.ones(nworld, 1, device=self.device)
        self._history: torch.Tensor | None = None
        self._worlds = torch.arange(nworld, device=self.device)
        self._nominal = {name: self.sim.model_fields[name][0].clone() for name in _OBJECT_FIELDS}
        self._sensors = {
            self.model.sensor(i).name: (int(self.model.sensor_adr[i]), int(self.model.sensor_dim[i]))
            for i in range(self.model.nsensor)
        }
        self._sensor_sums: dict[tuple[tuple[str, ...], ...], tuple[torch.Tensor, torch.Tensor]] = {}
        arm = task.robot.arm_actuators
        joints = self.model.actuator_trnid[arm.start : arm.stop, 0]
        # qpos addresses of the arm's joints, made once (observations read them inside captured steps)
        self.arm_qpos = torch.as_tensor(self.model.jnt_qposadr[joints], dtype=torch.long, device=self.device)
        self.reset()

    # --- reading ------------------------------------------------------------------------
    def sensor(self, name: str) -> torch.Tensor:
        """(nworld, dim) view of one named sensor, as float32."""
        address, dim = self._sensor_slot(name)
        return self.sim.sensordata[:, address : address + dim].float()

    def sensor_sums(self, groups: tuple[tuple[str, ...], ...]) -> torch.Tensor:
        """(nworld, len(groups)) float32: per group, the sum of its sensors' first values.

        One gather and one product however many sensors: the planner's rollouts ask for the
        robot's contact groups every step, and per-sensor reads were a tenth of a CPU
        control step's tensor operations. The index and the group matrix are made on the
        first call (eagerly: a captured step is recorded after eager runs) and kept."""
        made = self._sensor_sums.get(groups)
        if made is None:
            addresses = [self._sensor_slot(name)[0] for group in groups for name in group]
            index = torch.as_tensor(addresses, dtype=torch.long, device=self.device)
            membership = torch.zeros(len(addresses), len(groups), device=self.device)
            row = 0
            for column, group in enumerate(groups):
                membership[row : row + len(group), column] = 1.0
                row += len(group)
            made = self._sensor_sums[groups] = (index, membership)
        index, membership = made
        return self.sim.sensordata.index_select(1, index).float() @ membership

    def _sensor_slot(self, name: str) -> tuple[int, int]:
        """(address in sensordata, dimension) of a named sensor."""
        try:
            return self._sensors[name]
        except KeyError:
            raise KeyError(f"sensor {name!r} not in the {self.task.name} scene") from None

    def position_sensors(self) -> tuple[str, ...]:
        """Names of the scene's world-position sensors (base, hands, objects): its key points."""
        return tuple(name for name in self._sensors if name.endswith("_pos"))

    def observe(self) -> tuple[torch.Tensor, torch.Tensor]:
        """(noisy actor observation, exact critic observation)."""
        actor, critic = self.task.observe(self)
        noise = self.task.config.observation_noise
        if noise > 0:
            if self.device.type == "cuda":  # see __init__
                draw = torch.randn(actor.shape, device=self.device)
            else:
                draw = torch.randn(actor.shape, generator=self.generator)
            actor = actor + noise * self.noise_scale * draw.to(actor)
        return actor, critic

    # --- episodes -----------------------------------------------------------------------
    def reset(self, worlds: Worlds = None) -> tuple[torch.Tensor, torch.Tensor]:
        """Start new episodes in `worlds`: object randomised, initial state and goal sampled."""
        index = self.sim.indices(worlds)
        self.sim.reset(index)
        self._randomize(index)
        self.task.sample_episode(self, index)
        self.sim.forward()
        self.controller.reset(index)
        self.steps[index] = 0
        self._draw_deployment(index)
        actor, critic = self.observe()
        return self._begin_history(actor, index), critic

    def start(self, starts: torch.Tensor, worlds: Worlds = None) -> tuple[torch.Tensor, torch.Tensor]:
        """Start episodes in `worlds` from recorded start rows (`get_state` of freshly reset
        worlds, e.g. `tasks.episode_starts.draw`): the object parameters come from the
        rows' scales, so a policy and its teacher can face the very same episodes."""
        index = self.sim.indices(worlds)
        self.sim.reset(index)
        self.scales[index] = starts[:, -3:].to(self.scales)  # the row's object scales, before its physics
        self._apply_scales(index)
        self.set_state(starts, index)
        self._draw_deployment(index)
        actor, critic = self.observe()
        return self._begin_history(actor, index), critic

    def _draw_deployment(self, worlds: torch.Tensor) -> None:
        """A new episode's latency and noise factor; no draw at all where the preset has no
        deployment randomisation, so such runs draw exactly what they drew before it existed."""
        settings = self.task.config.deployment
        if not settings.active or worlds.numel() == 0:
            return
        n = worlds.numel()
        latency = torch.randint(0, settings.max_latency_cycles + 1, (n,), generator=self.generator)
        self.latency[worlds] = latency.to(self.device)
        self.noise_scale[worlds] = settings.noise_scale.sample(n, self.generator)[:, None].to(self.noise_scale)

    def _begin_history(self, actor: torch.Tensor, worlds: torch.Tensor) -> torch.Tensor:
        """A new episode has no past: its observation stands for every cycle before it."""
        depth = self.task.config.deployment.max_latency_cycles
        if depth == 0:
            return actor
        if self._history is None:
            self._history = actor[:, None].repeat(1, depth + 1, 1)
        self._history[worlds] = actor[worlds, None]
        return self._history[self._worlds, self.latency]

    def _delayed(self, actor: torch.Tensor) -> torch.Tensor:
        """Push this cycle's observation and hand each world the one `latency` cycles old
        (in place, so a captured step replays it)."""
        if self._history is None:
            return actor
        self._history[:, 1:] = self._history[:, :-1].clone()
        self._history[:, 0] = actor
        return self._history[self._worlds, self.latency]

    def _randomize(self, worlds: torch.Tensor) -> None:
        if self.task.object_body is None or worlds.numel() == 0:
            return
        settings = self.task.config.randomization
        n = worlds.numel()
        scales = torch.stack(
            [r.sample(n, self.generator) for r in (settings.mass_scale, settings.size_scale, settings.friction_scale)],
            dim=1,
        ).to(self.scales)
        self.scales[worlds] = scales
        self._apply_scales(worlds)

    def _apply_scales(self, worlds: torch.Tensor) -> None:
        """Write the worlds' object scales (mass, size, friction) into their model fields."""
        body = self.task.object_body
        if body is None or worlds.numel() == 0:
            return
        scales = self.scales[worlds]
        body_id = self.model.body(body).id
        geoms = torch.nonzero(torch.as_tensor(self.model.geom_bodyid == body_id)).flatten().to(self.device)
        fields = self.sim.model_fields
        mass, size, friction = (scales[:, i].to(fields["body_mass"].dtype) for i in range(3))
        fields["body_mass"][worlds, body_id] = self._nominal["body_mass"][body_id] * mass
        # A uniformly scaled solid: inertia grows with mass and the square of size.
        fields["body_inertia"][worlds, body_id] = self._nominal["body_inertia"][body_id] * (mass * size**2)[:, None]
        for geom in geoms.tolist():
            fields["geom_size"][worlds, geom] = self._nominal["geom_size"][geom] * size[:, None]
            fields["geom_friction"][worlds, geom] = self._nominal["geom_friction"][geom] * friction[:, None]
        self.sim.refresh_constants()

    def step(self, action: torch.Tensor, observe: bool = True) -> StepResult:
        """One 50 Hz high-level step of every world (planner rollouts skip `observe`):
        `command`, the physics substeps, `judge`."""
        self.command(self._checked(action))
        self.sim.step(self.physics_substeps)
        return self.judge(observe)

    def command(self, action: torch.Tensor) -> None:
        """The step's part before physics: the delta action moves the command and the frozen
        policy turns it into the actuators' targets (torch only: `Simulator.fused` can
        compile it)."""
        targets = self.controller.act(self.sim.qpos, self.sim.qvel, action)
        self.sim.ctrl[:] = targets.to(self.sim.dtype)

    def judge(self, observe: bool = True) -> StepResult:
        """The step's part after physics: the task's judgement of the new state, and the
        observation where asked (torch only, like `command`)."""
        self.steps += 1
        success = self.task.success(self)
        crashed = self.task.crashed(self)
        reward = self.task.sparse_reward(success, crashed)
        terminated = success | crashed
        truncated = ~terminated & (self.steps >= self.task.config.max_steps)
        actor, critic = self.observe() if observe else (None, None)
        if actor is not None:
            actor = self._delayed(actor)
        return StepResult(
            actor_obs=actor,
            critic_obs=critic,
            reward=reward,
            success=success,
            terminated=terminated,
            truncated=truncated,
            crashed=crashed,
            contact_mode=self.task.contact_mode(self),
        )

    def fused_step(self) -> Callable[[torch.Tensor], StepResult]:
        """`step` without the observation, its torch parts `Simulator.fused` (compiled on the
        CPU where asked): the page's plant and predictor, one world each, whose eager step
        is mostly dispatch."""
        command = self.sim.fused(self.command)
        judge = self.sim.fused(self._judge_unobserved)

        def step(action: torch.Tensor) -> StepResult:
            command(self._checked(action))
            self.sim.step(self.physics_substeps)
            return judge()

        return step

    def _checked(self, action: torch.Tensor) -> torch.Tensor:
        """`action` on this env's device, its shape checked (outside any compiled part)."""
        action = torch.as_tensor(action, device=self.device)
        if action.shape != (self.nworld, self.action_size):
            raise ValueError(f"action shape {tuple(action.shape)} must be ({self.nworld}, {self.action_size})")
        return action

    def _judge_unobserved(self) -> StepResult:
        return self.judge(observe=False)

    def captured_step(self) -> Callable[[torch.Tensor], StepResult]:
        """`step`, observation included, as one CUDA graph where the simulator records one
        (the learner's exploration and evaluation steps: eagerly, a step is a few hundred
        small kernels); `step` itself elsewhere. Recording runs two steps, so every world
        is reset afterwards. The result is a copy (`StepResult.clone`)."""
        if self.device.type != "cuda":
            return self.step
        action = torch.zeros(self.nworld, self.action_size, device=self.device)
        replay = self.sim.capture(lambda: self.step(action))
        self.reset()

        def step(new_action: torch.Tensor) -> StepResult:
            action.copy_(new_action)
            result = replay()
            return result.clone()

        return step

    @property
    def action_size(self) -> int:
        return self.task.robot.limits.size

    # --- tiling -------------------------------------------------------------------------
    def get_state(self, worlds: Worlds = None) -> torch.Tensor:
        """Everything a world needs to continue identically: physics, command, policy
        memory, goal, step count and object scales, as one float row per world."""
        index = self.sim.indices(worlds)
        return torch.cat(
            [
                self.sim.get_state(index).to(torch.float64),
                self.controller.get_state(index).double(),
                self.goal[index].double(),
                self.steps[index, None].double(),
                self.scales[index].double(),
            ],
            dim=1,
        )

    def set_state(self, states: torch.Tensor, worlds: Worlds = None) -> None:
        index = self.sim.indices(worlds)
        states = states.to(self.device)
        size = self.sim.layout.size
        self.sim.set_state(states[:, :size], index)
        controller_width = self.controller.get_state(index[:1]).shape[1]
        rest = states[:, size:]
        self.controller.set_state(rest[:, :controller_width].float(), index)
        rest = rest[:, controller_width:]
        self.goal[index] = rest[:, :3].float()
        self.steps[index] = rest[:, 3].round().long()
        self.scales[index] = rest[:, 4:7].float()
        self.sim.forward()

    def broadcast(self, source: Worlds, destination: Worlds, with_model: bool = True) -> None:
        """Tile: make `destination` worlds exact copies of `source` worlds (1 or one each).

        Object parameters are per-world model fields: `with_model` copies them too (needed
        when a tile starts an episode; replans within the episode can skip it)."""
        src, dst = self.sim.broadcast_pairs(source, destination)
        self.set_state(self.get_state(src), dst)
        if with_model:
            for field in self.sim.model_fields.values():
                field[dst] = field[src]
            self.sim.refresh_constants()
