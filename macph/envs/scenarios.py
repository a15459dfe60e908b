"""The paper's two MPE scenarios as vectorised reset / observation / reward functions.

* ``navigation`` = MPE ``simple_spread`` (cooperative navigation).
* ``communication`` = MPE ``simple_reference`` (cooperative communication).

Observations are gathered from one float32 feature buffer with the world axis last,
``F [C, N, W]`` with rows ``vel x, vel y | pos x, pos y | rel x (E rows) | rel y (E rows) |
scenario extras | 0``, where ``rel[e, i] = pos_e - pos_i``. A precomputed row index then yields
every agent's observation in the exact original order with one gather of contiguous rows (the
trailing zero row serves the always-zero entries and absent obstacle slots), and one transposed
copy gives the ``[W, N, obs_dim]`` result.
"""

from __future__ import annotations

import numpy as np

from .core import BatchedWorld, CounterRNG, KeepsViews

__all__ = ["Scenario", "Navigation", "Communication", "LANDMARK_COLORS", "SCENARIOS"]

LANDMARK_COLORS = np.array([[0.75, 0.25, 0.25], [0.25, 0.75, 0.25], [0.25, 0.25, 0.75]])
"""simple_reference landmark colours (red, green, blue), ``[3, 3]``."""


class Scenario(KeepsViews):
    """Base: entity layout plus the vectorised reset / observe / reward of one scenario."""

    name: str = ""
    n_agents: int
    n_landmarks: int
    dim_c: int
    act_heads: tuple[int, ...]
    agent_size: float = 0.05
    agents_collide: bool = False
    silent: bool = True
    base_obs_dim: int
    n_extra: int = 0
    """Scenario-specific rows of the feature buffer."""

    def make_world(self, num_worlds: int, n_obstacle_slots: int, physics) -> BatchedWorld:  # noqa: ANN001
        """A :class:`BatchedWorld` with this scenario's entities and ``n_obstacle_slots`` obstacle slots."""
        return BatchedWorld(
            num_worlds,
            self.n_agents,
            self.n_landmarks,
            n_obstacle_slots,
            self.dim_c,
            self.agent_size,
            self.agents_collide,
            physics,
            self.silent,
        )

    # -- observation plumbing --------------------------------------------------------------------
    def bind(self, world: BatchedWorld, visible_slots: int) -> None:
        """Allocate buffers for ``world``; ``visible_slots`` obstacle slots are appended to each obs."""
        W, N, E = world.W, world.N, world.E
        self.visible_slots = visible_slots
        self.obs_dim = self.base_obs_dim + 2 * visible_slots
        self.r_rel = 4
        self.r_extra = 4 + 2 * E
        self.r_zero = self.r_extra + self.n_extra
        self.C = self.r_zero + 1
        self.F = np.zeros((self.C, N, W), dtype=np.float32)
        self._make_views()
        self.goal = np.zeros((W, N), dtype=np.int64)
        self.set_obstacle_view(world, False)
        self.set_sensors(world, None, None, None)

    def set_sensors(
        self,
        world: BatchedWorld,
        landmark_offset: tuple[float, float] | None,
        message_permutation: tuple[int, ...] | None,
        goal_permutation: tuple[int, ...] | None,
    ) -> None:
        """A phase's hidden sensor changes (``Phase.landmark_obs_offset``, ``message_permutation``,
        ``goal_permutation``); None or the identity leaves the observation exactly as MPE's."""
        off = None if landmark_offset is None or tuple(landmark_offset) == (0.0, 0.0) else landmark_offset
        self.landmark_obs_offset = None if off is None else np.asarray(off, dtype=np.float32).reshape(2, 1, 1, 1)
        if message_permutation is not None or goal_permutation is not None:
            raise ValueError(f"{self.name}: message and goal permutations are for the communication scenario")

    def _make_views(self) -> None:
        """(Re)create the views that alias ``F`` (pickling would turn them into copies)."""
        _, N, W = self.F.shape
        E = (self.r_extra - self.r_rel) // 2
        self._F_flat = self.F.reshape(self.C * N, W)
        self._F_rel = self.F[self.r_rel : self.r_extra].reshape(2, E, N, W)

    def rel_rows(self, e: int, world: BatchedWorld) -> list[int]:
        """Feature rows of ``pos_e - pos_i`` (x, y)."""
        return [self.r_rel + e, self.r_rel + world.E + e]

    def base_rows(self, i: int, world: BatchedWorld) -> list[int]:
        """Feature rows of agent i's observation in the original order (without obstacle slots)."""
        raise NotImplementedError

    def set_obstacle_view(self, world: BatchedWorld, visible: bool) -> None:
        """Rebuild the gather index; obstacle slots show active obstacles only when ``visible``."""
        N, L = world.N, world.L
        flat = []
        for i in range(N):
            rows = self.base_rows(i, world)
            for k in range(self.visible_slots):
                if visible and world.obstacle_active[k]:
                    rows += self.rel_rows(N + L + k, world)
                else:
                    rows += [self.r_zero, self.r_zero]
            assert len(rows) == self.obs_dim
            flat += [r * N + i for r in rows]
        self.obs_index = np.asarray(flat, dtype=np.int64)

    def observe(self, world: BatchedWorld) -> np.ndarray:
        """Observations, float32 ``[W, N, obs_dim]`` (a fresh array)."""
        F = self.F
        F[0:2] = world.Vp
        F[2:4] = world.Pp[:, : world.N]
        self._F_rel[...] = world.rel
        if self.landmark_obs_offset is not None:  # landmarks observed where they are not
            self._F_rel[:, world.N : world.N + world.L] += self.landmark_obs_offset
        self._fill_extra(world)
        rows = self._F_flat[self.obs_index]  # [N * obs_dim, W], contiguous rows
        return np.ascontiguousarray(rows.T).reshape(world.W, world.N, self.obs_dim)

    def _fill_extra(self, world: BatchedWorld) -> None:
        pass

    def reset(self, world: BatchedWorld, rng: CounterRNG) -> None:
        """Draw a new episode's initial state in every world."""
        raise NotImplementedError

    def set_goals(self, world: BatchedWorld, goal: np.ndarray) -> None:
        """Set the scenario's goals ``[W, N]`` (no-op for scenarios without goals)."""
        self.goal[...] = goal

    def reward(self, world: BatchedWorld, convention: str, local_ratio: float) -> np.ndarray:
        """Per-agent learning reward, float32 ``[W, N]`` of the current (refreshed) state."""
        raise NotImplementedError

    def _place(self, world: BatchedWorld, rng: CounterRNG) -> None:
        # Agents and landmarks uniform in [-1, 1]^2, zero velocity and comm (MPE reset_world).
        N, L, W = world.N, world.L, world.W
        u = rng.uniform(-1.0, 1.0, 2 * (N + L)).reshape(W, N + L, 2)
        world.pos[:, : N + L] = u
        if world.landmark_range != 1.0 or world.landmark_offset != (0.0, 0.0):
            # a phase's landmark area: the same draws, mapped from [-1, 1) onto offset +- range
            world.pos[:, N : N + L] = np.asarray(world.landmark_offset) + world.landmark_range * u[:, N:]
        world.Vp[...] = 0.0
        world.Cp[...] = 0.0
        world.refresh()


class Navigation(Scenario):
    """simple_spread: N agents (size 0.15, colliding, silent) must cover N landmarks.

    Observation (6N): own vel (2), own pos (2), landmark pos - own pos (2N), other agents' pos -
    own pos (2(N-1)), other agents' comm (2(N-1), always zero). Action: 5-dim soft move vector.
    """

    name = "navigation"
    agent_size = 0.15
    agents_collide = True
    silent = True

    def __init__(self, n_agents: int = 3) -> None:
        if isinstance(n_agents, bool) or not isinstance(n_agents, (int, np.integer)) or n_agents < 1:
            raise ValueError(f"n_agents must be an int >= 1, got {n_agents!r}")
        self.n_agents = int(n_agents)
        self.n_landmarks = int(n_agents)
        self.dim_c = 2
        self.act_heads = (5,)
        self.base_obs_dim = 6 * self.n_agents

    def base_rows(self, i: int, world: BatchedWorld) -> list[int]:
        N = world.N
        rows = [0, 1, 2, 3]
        for l in range(world.L):
            rows += self.rel_rows(N + l, world)
        others = [j for j in range(N) if j != i]
        for j in others:
            rows += self.rel_rows(j, world)
        rows += [self.r_zero] * (world.dim_c * len(others))
        return rows

    def reset(self, world: BatchedWorld, rng: CounterRNG) -> None:
        self._place(world, rng)

    def reward(self, world: BatchedWorld, convention: str, local_ratio: float) -> np.ndarray:
        N, L = world.N, world.L
        g = world.dist[N : N + L].min(axis=1).sum(axis=0)  # [W]: sum_l min_a dist (= -global reward)
        out = np.empty((world.W, N), dtype=np.float32)
        if convention == "mpe":
            # Team reward R = sum_i r_i with r_i = -g - touch_i, given to every agent.
            g *= -N
            if world.T:
                g -= world.touching_total()  # other agents touching + obstacle penalty, summed over agents
            out[...] = g[:, None]
        else:
            out.T[...] = (local_ratio - 1.0) * g - local_ratio * world.touching()
        return out


class Communication(Scenario):
    """simple_reference: 2 speaking agents (non-colliding), 3 coloured landmarks, dim_c = 10.

    Agent i knows ``goal[i]``, the landmark its partner must reach, and has to tell it.
    Observation (21): own vel (2), landmark pos - own pos (6), colour of ``goal[i]`` (3), partner's
    comm (10). Action: move (5) + say (10); the comm state is the say vector as sent.
    """

    name = "communication"
    agent_size = 0.05
    agents_collide = False
    silent = False

    def __init__(self) -> None:
        self.n_agents = 2
        self.n_landmarks = 3
        self.dim_c = 10
        self.act_heads = (5, 10)
        self.base_obs_dim = 21
        self.n_extra = 3 + self.dim_c
        self.partner = np.array([1, 0])

    def base_rows(self, i: int, world: BatchedWorld) -> list[int]:
        rows = [0, 1]
        for l in range(world.L):
            rows += self.rel_rows(world.N + l, world)
        rows += list(range(self.r_extra, self.r_extra + self.n_extra))
        return rows

    def bind(self, world: BatchedWorld, visible_slots: int) -> None:
        super().bind(world, visible_slots)
        N = world.N
        # Flat index of (goal landmark of i, partner of i) in the [E, N] geometry, set with the goals.
        self._goal_base = (N * N + self.partner)[None, :]
        self._goal_flat = self._goal_base + N * self.goal
        self._worlds = np.arange(world.W)[:, None]
        c0 = self.r_extra + 3
        self._F_comm = self.F[c0 : c0 + self.dim_c]
        self._heard_from: np.ndarray | None = None
        self._colour_of = np.arange(self.n_landmarks)

    def set_sensors(
        self,
        world: BatchedWorld,
        landmark_offset: tuple[float, float] | None,
        message_permutation: tuple[int, ...] | None,
        goal_permutation: tuple[int, ...] | None,
    ) -> None:
        super().set_sensors(world, landmark_offset, None, None)
        for name, perm, n in (
            ("message_permutation", message_permutation, self.dim_c),
            ("goal_permutation", goal_permutation, self.n_landmarks),
        ):
            if perm is not None and len(perm) != n:
                raise ValueError(f"{name} must permute the {n} {name.split('_')[0]} slots, got {list(perm)}")
        identity = message_permutation is None or list(message_permutation) == list(range(self.dim_c))
        # heard[p[s]] = said[s]  <=>  heard[k] = said[p^-1[k]]
        self._heard_from = None if identity else np.argsort(np.asarray(message_permutation))
        # colour c names landmark p[c]: the goal landmark g is shown as the colour p^-1[g]
        gp = np.arange(self.n_landmarks) if goal_permutation is None else np.asarray(goal_permutation)
        self._colour_of = np.argsort(gp)
        self.F[self.r_extra : self.r_extra + 3] = LANDMARK_COLORS[self._colour_of[self.goal]].T

    def set_goals(self, world: BatchedWorld, goal: np.ndarray) -> None:
        """Set ``goal [W, N]`` (landmark index agent i's partner must reach) and the colour features (the colour
        that names the goal: :data:`LANDMARK_COLORS` of the goal, or of the phase's ``goal_permutation``)."""
        self.goal[...] = goal
        self._goal_flat = self._goal_base + world.N * self.goal
        self.F[self.r_extra : self.r_extra + 3] = LANDMARK_COLORS[self._colour_of[self.goal]].T  # [3, N, W]

    def reset(self, world: BatchedWorld, rng: CounterRNG) -> None:
        self.set_goals(world, rng.integers(world.L, world.N))
        self._place(world, rng)

    def _fill_extra(self, world: BatchedWorld) -> None:
        if self._heard_from is None:
            self._F_comm[...] = world.Cp[:, self.partner]
        else:  # a phase's hidden message permutation
            self._F_comm[...] = world.Cp[self._heard_from][:, self.partner]

    def reward(self, world: BatchedWorld, convention: str, local_ratio: float) -> np.ndarray:
        # d2[w, i] = ||partner(i) - goal landmark of i||^2: the distance agent i is rewarded on.
        d2 = world.d2_flat[self._goal_flat, self._worlds]  # [W, N]
        out = np.empty((world.W, world.N), dtype=np.float32)
        if convention == "mpe":
            # r_i = -||partner - partner's goal||^2 - obstacle cost; team reward R = sum_i r_i.
            R = d2.sum(axis=1)
            if world.T:
                R += world.touching_total()
            out[...] = -R[:, None]
        else:
            local = -np.sqrt(d2)
            glob = local.mean(axis=1, keepdims=True)
            out[...] = (1.0 - local_ratio) * glob + local_ratio * local - local_ratio * world.touching().T
        return out


SCENARIOS = {"navigation": Navigation, "communication": Communication}
"""Base scenario name -> class."""
