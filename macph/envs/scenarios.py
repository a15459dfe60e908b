"""The paper's two MPE scenarios as vectorised reset / observation / reward functions.

* ``navigation`` = MPE ``simple_spread`` (cooperative navigation).
* ``communication`` = MPE ``simple_reference`` (cooperative communication).

Observations are gathered from one float32 feature buffer per world and agent,
``F [W, N, 4 + 2E + extra + 1]`` = ``vel(2) | pos(2) | pos_e - pos_i for every entity (2E) |
scenario extras | 0``, with a precomputed index array per agent: one fancy-index gather yields the
exact original observation order (the trailing zero column serves the always-zero entries).
"""

from __future__ import annotations

import numpy as np

from .core import BatchedWorld, CounterRNG

__all__ = ["Scenario", "Navigation", "Communication", "LANDMARK_COLORS", "SCENARIOS"]

LANDMARK_COLORS = np.array([[0.75, 0.25, 0.25], [0.25, 0.75, 0.25], [0.25, 0.25, 0.75]])
"""simple_reference landmark colours (red, green, blue), ``[3, 3]``."""


class Scenario:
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
    """Scenario-specific columns of the feature buffer."""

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
        self.c_rel = 4
        self.c_extra = 4 + 2 * E
        self.c_zero = self.c_extra + self.n_extra
        self.F = np.zeros((W, N, self.c_zero + 1), dtype=np.float32)
        self.rel = np.zeros((W, N, E, 2))
        self._agent_rows = np.arange(N)[:, None]
        self.goal = np.zeros((W, N), dtype=np.int64)
        self.set_obstacle_view(world, False)

    def rel_cols(self, e: int) -> list[int]:
        """Feature columns of ``pos_e - pos_i``."""
        return [self.c_rel + 2 * e, self.c_rel + 2 * e + 1]

    def base_index(self, i: int, world: BatchedWorld) -> list[int]:
        """Feature columns of agent i's observation in the original order (without obstacle slots)."""
        raise NotImplementedError

    def set_obstacle_view(self, world: BatchedWorld, visible: bool) -> None:
        """Rebuild the gather index; obstacle slots show active obstacles only when ``visible``."""
        N, L = world.N, world.L
        rows = []
        for i in range(N):
            idx = self.base_index(i, world)
            for k in range(self.visible_slots):
                if visible and world.obstacle_active[k]:
                    idx += self.rel_cols(N + L + k)
                else:
                    idx += [self.c_zero, self.c_zero]
            rows.append(idx)
        self.obs_index = np.asarray(rows, dtype=np.int64)
        assert self.obs_index.shape == (N, self.obs_dim)

    def _fill_features(self, world: BatchedWorld) -> None:
        N = world.N
        F = self.F
        F[:, :, 0:2] = world.vel
        F[:, :, 2:4] = world.pos[:, :N]
        # rel[w, i, e] = pos[w, e] - pos[w, i], float64 (rewards read it), then cast into F.
        np.subtract(world.pos[:, None, :, :], world.pos[:, :N, None, :], out=self.rel)
        F[:, :, self.c_rel : self.c_extra] = self.rel.reshape(world.W, N, -1)

    def observe(self, world: BatchedWorld) -> np.ndarray:
        """Observations, float32 ``[W, N, obs_dim]`` (a fresh array)."""
        self._fill_features(world)
        self._fill_extra(world)
        return self.F[:, self._agent_rows, self.obs_index]

    def _fill_extra(self, world: BatchedWorld) -> None:
        pass

    def reset(self, world: BatchedWorld, rng: CounterRNG) -> None:
        """Draw a new episode's initial state in every world."""
        raise NotImplementedError

    def reward(self, world: BatchedWorld, convention: str, local_ratio: float) -> np.ndarray:
        """Per-agent learning reward, float32 ``[W, N]``; call right after :meth:`observe`."""
        raise NotImplementedError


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

    def base_index(self, i: int, world: BatchedWorld) -> list[int]:
        N = world.N
        idx = [0, 1, 2, 3]
        for l in range(world.L):
            idx += self.rel_cols(N + l)
        others = [j for j in range(N) if j != i]
        for j in others:
            idx += self.rel_cols(j)
        idx += [self.c_zero] * (world.dim_c * len(others))
        return idx

    def reset(self, world: BatchedWorld, rng: CounterRNG) -> None:
        N, L, W = world.N, world.L, world.W
        u = rng.uniform(-1.0, 1.0, 2 * (N + L)).reshape(W, N + L, 2)
        world.pos[:, : N + L] = u
        world.vel[...] = 0.0
        world.comm[...] = 0.0
        world.refresh()

    def reward(self, world: BatchedWorld, convention: str, local_ratio: float) -> np.ndarray:
        N, L = world.N, world.L
        r = self.rel[:, :, N : N + L]
        d = np.sqrt(np.einsum("wnlk,wnlk->wnl", r, r))
        glob = -d.min(axis=1).sum(axis=1)  # [W]: -sum_l min_a dist, the same for every agent
        touch = world.touching()  # [W, N]: other agents touching i + obstacle contact penalty
        out = np.empty((world.W, N), dtype=np.float32)
        if convention == "mpe":
            # Team reward R = sum_i r_i with r_i = glob - touch_i, given to every agent.
            out[...] = (N * glob - touch.sum(axis=1))[:, None]
        else:
            out[...] = (1.0 - local_ratio) * glob[:, None] - local_ratio * touch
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

    def base_index(self, i: int, world: BatchedWorld) -> list[int]:
        idx = [0, 1]
        for l in range(world.L):
            idx += self.rel_cols(world.N + l)
        idx += list(range(self.c_extra, self.c_extra + self.n_extra))
        return idx

    def bind(self, world: BatchedWorld, visible_slots: int) -> None:
        super().bind(world, visible_slots)
        W, N, E = world.W, world.N, world.E
        # Flat row of rel[w, partner(i), goal entity of i] in rel.reshape(-1, 2), set at reset.
        self._rel_base = (np.arange(W)[:, None] * N + self.partner[None, :]) * E + N
        self._goal_rows = self._rel_base + self.goal

    def set_goals(self, world: BatchedWorld, goal: np.ndarray) -> None:
        """Set ``goal [W, N]`` (landmark index agent i's partner must reach) and the colour features."""
        self.goal[...] = goal
        self._goal_rows = self._rel_base + self.goal
        self.F[:, :, self.c_extra : self.c_extra + 3] = LANDMARK_COLORS[self.goal]

    def reset(self, world: BatchedWorld, rng: CounterRNG) -> None:
        N, L, W = world.N, world.L, world.W
        self.set_goals(world, rng.integers(L, N))
        u = rng.uniform(-1.0, 1.0, 2 * (N + L)).reshape(W, N + L, 2)
        world.pos[:, : N + L] = u
        world.vel[...] = 0.0
        world.comm[...] = 0.0
        world.refresh()

    def _fill_extra(self, world: BatchedWorld) -> None:
        c0 = self.c_extra + 3
        self.F[:, :, c0 : c0 + self.dim_c] = world.comm[:, self.partner]

    def reward(self, world: BatchedWorld, convention: str, local_ratio: float) -> np.ndarray:
        g = self.rel.reshape(-1, 2)[self._goal_rows]  # [W, N, 2]: partner -> partner's goal
        d2 = np.einsum("wnk,wnk->wn", g, g)
        touch = world.touching()
        out = np.empty((world.W, world.N), dtype=np.float32)
        if convention == "mpe":
            # r_i = -||partner - partner's goal||^2 - obstacle cost; team reward R = sum_i r_i.
            out[...] = -(d2.sum(axis=1) + touch.sum(axis=1))[:, None]
        else:
            local = -np.sqrt(d2)
            glob = local.mean(axis=1, keepdims=True)
            out[...] = (1.0 - local_ratio) * glob + local_ratio * local - local_ratio * touch
        return out


SCENARIOS = {"navigation": Navigation, "communication": Communication}
"""Base scenario name -> class."""
