"""``make_vec_env`` and :class:`VecEnv`: W lockstep worlds of one scenario under a change-point schedule."""

from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np

from ..spec import EnvSpec
from .core import CONVENTIONS, BatchedWorld, CounterRNG, PhysicsConfig
from .scenarios import SCENARIOS, Communication, Scenario
from .schedule import Phase, Schedule, paper_schedule

__all__ = ["SCENARIO_NAMES", "WorldState", "VecEnv", "check_phases", "make_vec_env", "original_view"]

SCENARIO_NAMES = ("navigation", "communication", "navigation-ns", "communication-ns")
"""Valid ``scenario`` arguments of :func:`make_vec_env`."""

EPISODE_LENGTH = 25


@dataclass(frozen=True)
class WorldState:
    """A full copy of a :class:`VecEnv`'s world state (numpy arrays are copies)."""

    positions: np.ndarray
    """float64 ``[W, E, 2]``: agents, then landmarks, then obstacle slots."""
    velocities: np.ndarray
    """float64 ``[W, N, 2]``: agent velocities."""
    comm: np.ndarray
    """float64 ``[W, N, dim_c]``: communication states."""
    goals: np.ndarray
    """int64 ``[W, N]``: communication: index of the landmark agent i's partner must reach (zeros otherwise)."""
    obstacle_positions: np.ndarray
    """float64 ``[K, 2]``: obstacle slot centres (shared by all worlds)."""
    obstacle_active: np.ndarray
    """bool ``[K]``: which obstacle slots exist in the current phase."""
    obstacle_radius: float
    """Obstacle radius of the current phase."""
    phase_index: int
    """Schedule phase the worlds are configured with."""
    episode: int
    """Episode index passed to the last ``reset``."""
    step: int
    """Steps taken in the current episode."""
    rng_counter: np.ndarray
    """uint64 ``[W]``: random draws consumed per world."""

    def copy(self) -> WorldState:
        """Deep copy."""
        return WorldState(**{f.name: _copy(getattr(self, f.name)) for f in fields(self)})


def _copy(x):  # noqa: ANN001, ANN202
    return x.copy() if isinstance(x, np.ndarray) else x


def original_view(team_return: np.ndarray | float, n_agents: int) -> np.ndarray | float:
    """The original MADDPG code's logged episode reward: the sum over agents of what each agent
    received, i.e. ``N * sum_t R_t`` (here without the original's constant self-collision term,
    which would add ``-N * N`` per step, e.g. -225 per navigation episode with N = 3)."""
    return n_agents * team_return


class VecEnv:
    """W independent worlds of one scenario, stepped in lockstep (build it with :func:`make_vec_env`).

    The scenario instance is bound to this env's buffers; do not share it between envs.

    ``reset(episode)`` configures all worlds with the schedule's phase for that episode and draws
    new initial states (per-world random streams); ``step(act)`` advances every world one step.
    """

    def __init__(
        self,
        scenario: Scenario,
        num_worlds: int,
        seed: int,
        convention: str = "mpe",
        schedule: Schedule | None = None,
        local_ratio: float = 0.5,
        episode_length: int = EPISODE_LENGTH,
        name: str | None = None,
    ) -> None:
        if convention not in CONVENTIONS:
            raise ValueError(f"convention must be one of {CONVENTIONS}, got {convention!r}")
        if isinstance(num_worlds, bool) or not isinstance(num_worlds, (int, np.integer)) or num_worlds < 1:
            raise ValueError(f"num_worlds must be an int >= 1, got {num_worlds!r}")
        if not 0.0 <= local_ratio <= 1.0:
            raise ValueError(f"local_ratio must be in [0, 1], got {local_ratio!r}")
        self.scenario = scenario
        self.name = name or scenario.name
        self.schedule = schedule if schedule is not None else Schedule.stationary()
        self.convention = convention
        self.local_ratio = float(local_ratio)
        self.num_worlds = int(num_worlds)
        self.seed = int(seed)
        self.physics = PhysicsConfig(convention=convention)
        check_phases(self.schedule.phases, scenario)
        self.world: BatchedWorld = scenario.make_world(self.num_worlds, self.schedule.max_obstacles, self.physics)
        visible_slots = self.schedule.max_obstacles if self.schedule.any_visible else 0
        scenario.bind(self.world, visible_slots)
        self.rng = CounterRNG(self.seed, self.num_worlds)
        self.spec = EnvSpec(
            n_agents=scenario.n_agents,
            obs_dim=scenario.obs_dim,
            act_heads=tuple(scenario.act_heads),
            episode_length=int(episode_length),
        )
        self.n_agents = scenario.n_agents
        self.obs_dim = scenario.obs_dim
        self.act_dim = self.spec.act_dim
        self.episode_length = int(episode_length)
        self.phase_index = -1
        self.episode = 0
        self.t = self.episode_length  # no episode running until the first reset
        self._act_shape = (self.num_worlds, self.n_agents, self.act_dim)
        self._clip = convention == "pettingzoo"  # mpe2 wraps continuous envs in ClipOutOfBoundsWrapper
        self._configure_phase(0)

    # -- phases ------------------------------------------------------------------------------------
    def _configure_phase(self, k: int) -> None:
        ph, w = self.schedule.phases[k], self.world
        # the change kinds first: set_obstacles rebuilds the contact pairs (mass, collision penalty)
        w.collision_penalty = float(ph.collision_penalty)
        w.set_dynamics(ph.damping, ph.mass, ph.accel, ph.max_speed, ph.disabled_agents, pairs=False)
        w.set_landmark_area(ph.landmark_range, ph.landmark_offset)
        w.set_action_map(ph.action_matrices(w.N))
        self.scenario.set_sensors(w, ph.landmark_obs_offset, ph.message_permutation, ph.goal_permutation)
        pos = self.schedule.obstacle_positions(k) if ph.n_obstacles else np.zeros((0, 2))
        w.set_obstacles(pos, ph.radius, ph.contact_penalty, ph.obstacles_push_all)
        self.scenario.set_obstacle_view(self.world, ph.visible)
        self.phase_index = k

    @property
    def phase(self) -> Phase:
        """The :class:`~macph.envs.schedule.Phase` the worlds are in."""
        return self.schedule.phases[self.phase_index]

    # -- episode API -------------------------------------------------------------------------------
    def reset(self, episode: int = 0) -> np.ndarray:
        """Start episode ``episode`` in every world; returns obs float32 ``[W, N, obs_dim]``."""
        k = self.schedule.phase_at(episode)
        if k != self.phase_index:
            self._configure_phase(k)
        self.episode = int(episode)
        self.t = 0
        self.scenario.reset(self.world, self.rng)
        return self.scenario.observe(self.world)

    def step(self, act: np.ndarray) -> tuple[np.ndarray, np.ndarray, bool]:
        """Advance all worlds; ``act`` float ``[W, N, act_dim]`` soft action vectors.

        Returns obs float32 ``[W, N, obs_dim]``, reward float32 ``[W, N]`` and ``done`` (True once
        ``episode_length`` steps have been taken; call ``reset`` before stepping again).
        """
        if self.t >= self.episode_length:
            raise RuntimeError("episode is over: call reset(episode) before step")
        if act.shape != self._act_shape:
            raise ValueError(f"act must have shape {self._act_shape}, got {act.shape}")
        if self._clip:
            act = np.clip(act, 0.0, 1.0)
        move = act[..., :5]
        say = act[..., 5:] if self.act_dim > 5 else None
        self.world.step(move, say)
        self.t += 1
        obs = self.scenario.observe(self.world)
        rew = self.scenario.reward(self.world, self.convention, self.local_ratio)
        return obs, rew, self.t >= self.episode_length

    @property
    def last_dones(self) -> np.ndarray:
        """float32 ``[W, N]`` per-agent terminal flags of the last ``step``: always zeros (MPE has no
        terminal states and the time limit is not one). The trainer reads this for every env, so that
        third-party envs (:class:`~macph.envs.external.ExternalVecEnv`) can report terminations."""
        return np.zeros((self.num_worlds, self.n_agents), dtype=np.float32)  # no state: pickles stay as they were

    def original_view(self, team_return: np.ndarray | float) -> np.ndarray | float:
        """The original code's logged "sum over agents" episode reward, ``N * sum_t R_t`` (see :func:`original_view`)."""
        return original_view(team_return, self.n_agents)

    # -- state -------------------------------------------------------------------------------------
    def get_state(self) -> WorldState:
        """A copy of the full world state."""
        w = self.world
        N, L = w.N, w.L
        return WorldState(
            positions=w.pos.copy(),
            velocities=w.vel.copy(),
            comm=w.comm.copy(),
            goals=self.scenario.goal.copy(),
            obstacle_positions=w.pos[0, N + L :].copy(),
            obstacle_active=w.obstacle_active.copy(),
            obstacle_radius=float(w.size[N + L]) if w.K else self.phase.radius,
            phase_index=self.phase_index,
            episode=self.episode,
            step=self.t,
            rng_counter=self.rng.counter.copy(),
        )

    def set_state(self, state: WorldState) -> None:
        """Put every world into ``state`` (shapes must match this env)."""
        w = self.world
        for name, arr, shape in (
            ("positions", state.positions, w.pos.shape),
            ("velocities", state.velocities, w.vel.shape),
            ("comm", state.comm, w.comm.shape),
            ("goals", state.goals, self.scenario.goal.shape),
            ("rng_counter", state.rng_counter, self.rng.counter.shape),
        ):
            if np.shape(arr) != shape:
                raise ValueError(f"state.{name} must have shape {shape}, got {np.shape(arr)}")
        if state.phase_index != self.phase_index:
            self._configure_phase(int(state.phase_index))
        w.pos[...] = state.positions
        w.vel[...] = state.velocities
        w.comm[...] = state.comm
        # Obstacle layout may differ from the schedule's (e.g. a hand-made test state).
        act = np.asarray(state.obstacle_active, dtype=bool)
        w.set_obstacles(
            np.asarray(state.obstacle_positions, dtype=np.float64)[act] if act.any() else np.zeros((0, 2)),
            state.obstacle_radius,
            self.phase.contact_penalty,
            self.phase.obstacles_push_all,
        )
        if act.any() and not np.all(act[: act.sum()]):
            raise ValueError(f"state.obstacle_active must fill slots from the first, got {act}")
        self.scenario.set_goals(w, np.asarray(state.goals, dtype=np.int64))
        self.scenario.set_obstacle_view(w, self.phase.visible)
        self.rng.counter[...] = state.rng_counter
        self.episode = int(state.episode)
        self.t = int(state.step)
        w.refresh()

    def observe(self) -> np.ndarray:
        """Current observations, float32 ``[W, N, obs_dim]``, without stepping."""
        return self.scenario.observe(self.world)

    def evaluate(self) -> tuple[np.ndarray, np.ndarray]:
        """Observations and rewards of the current state, without stepping (as ``step`` would report them)."""
        obs = self.scenario.observe(self.world)
        return obs, self.scenario.reward(self.world, self.convention, self.local_ratio)


_SENSOR_SCENARIOS = (Communication,)
"""Scenarios with messages and goal colours (the ones ``message_permutation`` and ``goal_permutation`` change)."""


def check_phases(phases: tuple[Phase, ...] | list[Phase], scenario: Scenario) -> None:
    """Refuse phases that do not fit ``scenario``: a disabled agent it does not have, per-agent masses for
    another number of agents, or a collision penalty for agents that never collide (communication), which
    would change nothing."""
    for k, ph in enumerate(phases):
        if isinstance(ph.mass, tuple) and len(ph.mass) != scenario.n_agents:
            raise ValueError(
                f"phase {k}: mass gives {len(ph.mass)} per-agent values, but {scenario.name} has "
                f"{scenario.n_agents} agents"
            )
        bad = [i for i in ph.disabled_agents if i >= scenario.n_agents]
        if bad:
            raise ValueError(
                f"phase {k}: disabled_agents {list(ph.disabled_agents)} names agent(s) {bad}, but "
                f"{scenario.name} has {scenario.n_agents} agents (0..{scenario.n_agents - 1})"
            )
        if not isinstance(ph.action_map, str) and len(ph.action_map) != scenario.n_agents:
            raise ValueError(
                f"phase {k}: action_map gives {len(ph.action_map)} per-agent maps, but {scenario.name} has "
                f"{scenario.n_agents} agents"
            )
        for name, size, what in (
            ("message_permutation", getattr(scenario, "dim_c", 0), "say slots"),
            ("goal_permutation", scenario.n_landmarks, "landmarks"),
        ):
            perm = getattr(ph, name)
            if perm is None:
                continue
            if scenario.silent or not isinstance(scenario, _SENSOR_SCENARIOS):
                raise ValueError(
                    f"phase {k}: {name} is for the communication scenario, {scenario.name} has no messages or goal colours"
                )
            if len(perm) != size:
                raise ValueError(f"phase {k}: {name} must permute the {size} {what}, got {list(perm)}")
        if ph.collision_penalty != 1.0 and not scenario.agents_collide:
            raise ValueError(
                f"phase {k}: collision_penalty={ph.collision_penalty} would change nothing: "
                f"{scenario.name} agents never collide with each other"
            )


def make_vec_env(
    scenario: str,
    num_worlds: int,
    seed: int,
    convention: str = "mpe",
    schedule: Schedule | None = None,
    **scenario_kwargs,
) -> VecEnv:
    """Build ``num_worlds`` lockstep worlds of ``scenario``.

    scenario: ``navigation``, ``communication``, ``navigation-ns`` or ``communication-ns``; the ``-ns``
    variants default to the paper's schedule (:func:`~macph.envs.schedule.paper_schedule` with
    ``seed``), the standard ones to a stationary obstacle-free schedule (either can take ``schedule``).
    convention: ``mpe`` (default) or ``pettingzoo``.
    scenario_kwargs: ``n_agents`` (navigation only), ``local_ratio`` (pettingzoo convention, 0.5),
    ``episode_length`` (25).
    """
    if scenario not in SCENARIO_NAMES:
        raise ValueError(f"scenario must be one of {SCENARIO_NAMES}, got {scenario!r}")
    if convention not in CONVENTIONS:
        raise ValueError(f"convention must be one of {CONVENTIONS}, got {convention!r}")
    base = scenario.removesuffix("-ns")
    env_kwargs = {k: scenario_kwargs.pop(k) for k in ("local_ratio", "episode_length") if k in scenario_kwargs}
    try:
        sc = SCENARIOS[base](**scenario_kwargs)
    except TypeError as e:
        raise ValueError(f"bad scenario_kwargs for {scenario!r}: {e}") from None
    if schedule is None and scenario.endswith("-ns"):
        schedule = paper_schedule(scenario, seed=0)
    return VecEnv(sc, num_worlds, seed, convention, schedule, name=scenario, **env_kwargs)
