"""Batched particle world: W independent MPE worlds stepped in lockstep.

State is structure-of-arrays over a leading world axis; the step is a fixed sequence of
vectorised numpy operations (no Python loops over worlds or entities). Entity order is
``agents (N) | landmarks (L) | obstacle slots (K)``, as MPE's ``world.entities`` (agents first).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["CONVENTIONS", "PhysicsConfig", "CounterRNG", "BatchedWorld"]

CONVENTIONS = ("mpe", "pettingzoo")
"""``mpe``: original OpenAI MPE (semi-implicit Euler, u_x = a1 - a2). ``pettingzoo``: Farama mpe2 v3
(position moves with the old velocity, u_x = a2 - a1, local_ratio rewards)."""


@dataclass(frozen=True)
class PhysicsConfig:
    """MPE physics constants (``multiagent/core.py``)."""

    dt: float = 0.1
    """Integration time step."""
    damping: float = 0.25
    """Fraction of velocity lost per step."""
    contact_force: float = 100.0
    """Stiffness of the soft contact."""
    contact_margin: float = 1e-3
    """Softplus width k of the contact penetration."""
    sensitivity: float = 5.0
    """Action-to-force gain (MPE's default when ``agent.accel`` is unset)."""
    convention: str = "mpe"
    """Integration order and action signs, one of :data:`CONVENTIONS`."""

    def __post_init__(self) -> None:
        if self.convention not in CONVENTIONS:
            raise ValueError(f"convention must be one of {CONVENTIONS}, got {self.convention!r}")


_GOLDEN = np.uint64(0x9E3779B97F4A7C15)
_M1 = np.uint64(0xBF58476D1CE4E5B9)
_M2 = np.uint64(0x94D049BB133111EB)


def _splitmix(x: np.ndarray) -> np.ndarray:
    """SplitMix64 finaliser on a uint64 array (wrapping arithmetic)."""
    z = x + _GOLDEN
    z = (z ^ (z >> np.uint64(30))) * _M1
    z = (z ^ (z >> np.uint64(27))) * _M2
    return z ^ (z >> np.uint64(31))


class CounterRNG:
    """Counter-based random numbers, one independent stream per world.

    Draw ``j`` of world ``w`` is ``splitmix64(key_w + j * golden)`` with ``key_w`` derived from
    ``(seed, w)`` only, so a world's numbers never depend on the batch size or on other worlds,
    and a whole batch is drawn with a handful of vectorised operations.
    """

    def __init__(self, seed: int, num_worlds: int) -> None:
        with np.errstate(over="ignore"):
            s = _splitmix(np.array([int(seed) % (1 << 64)], dtype=np.uint64))
            w = np.arange(num_worlds, dtype=np.uint64)
            self.keys = _splitmix(s ^ _splitmix(w * _M1 + np.uint64(0x632BE59BD9B4E019)))
        self.counter = np.zeros(num_worlds, dtype=np.uint64)
        """Draws consumed so far per world, uint64 ``[W]`` (part of the world state)."""

    def _bits(self, n: int) -> np.ndarray:
        j = self.counter[:, None] + np.arange(n, dtype=np.uint64)[None, :]
        self.counter += np.uint64(n)
        with np.errstate(over="ignore"):
            return _splitmix(self.keys[:, None] + j * _GOLDEN)

    def uniform(self, low: float, high: float, n: int) -> np.ndarray:
        """``n`` uniform draws in ``[low, high)`` per world, float64 ``[W, n]``."""
        u = (self._bits(n) >> np.uint64(11)).astype(np.float64) * (1.0 / (1 << 53))
        return low + (high - low) * u

    def integers(self, high: int, n: int) -> np.ndarray:
        """``n`` integers in ``[0, high)`` per world, int64 ``[W, n]``."""
        return np.minimum((self.uniform(0.0, 1.0, n) * high).astype(np.int64), high - 1)


class BatchedWorld:
    """W lockstep worlds of N movable agents, L landmarks and K obstacle slots.

    Arrays (float64 unless noted):
      * ``pos [W, E, 2]`` positions of all entities (E = N + L + K); only agents move.
      * ``vel [W, N, 2]`` agent velocities (landmarks and obstacles are immovable).
      * ``comm [W, N, dim_c]`` communication states (the last say vector; zeros when silent).
      * ``size [E]``, ``mass [N]``, ``collide [E]`` (bool): entity properties, shared by all worlds.
      * ``obstacle_active [K]`` (bool): which obstacle slots exist in the current phase.
    Contact pairs are precomputed (``set_pairs``) whenever the set of colliding entities changes,
    which happens only at an episode boundary.
    """

    def __init__(
        self,
        num_worlds: int,
        n_agents: int,
        n_landmarks: int,
        n_obstacles: int,
        dim_c: int,
        agent_size: float,
        agents_collide: bool,
        physics: PhysicsConfig,
        silent: bool,
    ) -> None:
        W, N, L, K = num_worlds, n_agents, n_landmarks, n_obstacles
        self.W, self.N, self.L, self.K, self.E = W, N, L, K, N + L + K
        self.dim_c = dim_c
        self.physics = physics
        self.silent = silent
        self.agents_collide = agents_collide
        self.pos = np.zeros((W, self.E, 2))
        self.vel = np.zeros((W, N, 2))
        self.comm = np.zeros((W, N, dim_c))
        self.size = np.concatenate([np.full(N, agent_size), np.full(L, 0.05), np.full(K, 0.2)])
        self.mass = np.ones(N)
        self.collide = np.concatenate([np.full(N, agents_collide), np.zeros(L, bool), np.zeros(K, bool)])
        self.obstacle_active = np.zeros(K, bool)
        self.obstacle_penalty = 1.0
        self.obstacles_push_all = True
        # Action-vector -> force map: u = a[:5] @ A (times sensitivity), so one matmul per step.
        A = np.zeros((5, 2))
        sign = 1.0 if physics.convention == "mpe" else -1.0
        A[1, 0], A[2, 0], A[3, 1], A[4, 1] = sign, -sign, sign, -sign
        self.act_to_force = A * physics.sensitivity
        self._force = np.empty((W, N, 2))
        self._tmp = np.empty((W, N, 2))
        self.set_pairs()

    # -- configuration (episode boundaries only) -----------------------------------------------
    def set_obstacles(
        self, positions: np.ndarray, radius: float, penalty: float, push_all: bool
    ) -> None:
        """Activate the first ``len(positions)`` obstacle slots at ``positions [k, 2]`` in every world."""
        N, L, k = self.N, self.L, len(positions)
        if k > self.K:
            raise ValueError(f"n_obstacles must be <= {self.K} obstacle slots, got {k}")
        self.obstacle_active[:] = False
        self.obstacle_active[:k] = True
        self.pos[:, N + L :, :] = 0.0
        if k:
            self.pos[:, N + L : N + L + k, :] = positions[None]
        self.size[N + L :] = radius
        self.obstacle_penalty = float(penalty)
        self.obstacles_push_all = bool(push_all)
        self.collide[N + L :] = self.obstacle_active
        self.set_pairs()

    def set_pairs(self) -> None:
        """Precompute the contact pair lists, difference and incidence matrices.

        Pairs: agent-agent (when agents collide) and agent-active-obstacle (always, for the contact
        penalty; they push only when ``obstacles_push_all`` or the agents collide).
        """
        N, L = self.N, self.L
        ia, ib, push, pen_a, pen_b = [], [], [], [], []
        if self.agents_collide:
            for a in range(N):
                for b in range(a + 1, N):
                    ia.append(a), ib.append(b), push.append(1.0), pen_a.append(1.0), pen_b.append(1.0)
        for a in range(N):
            for k in np.flatnonzero(self.obstacle_active):
                pushes = self.obstacles_push_all or self.agents_collide
                ia.append(a), ib.append(N + L + int(k)), push.append(1.0 if pushes else 0.0)
                pen_a.append(self.obstacle_penalty), pen_b.append(0.0)
        P = len(ia)
        self.P = P
        self.pair_a = np.asarray(ia, dtype=np.int64)
        self.pair_b = np.asarray(ib, dtype=np.int64)
        self.pair_dmin = self.size[self.pair_a] + self.size[self.pair_b] if P else np.zeros(0)
        # Force incidence [N, P]: +force on a, -force on b (b is an agent only in agent-agent pairs;
        # obstacles are immovable, so they receive nothing).
        inc = np.zeros((N, P))
        touch = np.zeros((P, N))
        for p in range(P):
            inc[ia[p], p] = push[p]
            touch[p, ia[p]] = pen_a[p]
            if ib[p] < N:
                inc[ib[p], p] = -push[p]
                touch[p, ib[p]] = pen_b[p]
        self.pair_inc = inc
        self.pair_touch = touch
        """``touch[p, i]``: reward cost for agent i when pair p is in contact (1 for another agent,
        the phase's contact penalty for an obstacle)."""
        self.delta = np.zeros((self.W, P, 2))
        self.dist = np.ones((self.W, P))
        self._pen = np.empty((self.W, P))
        self.refresh()

    def refresh(self) -> None:
        """Recompute the cached pair geometry from ``pos`` (after a reset or ``set_state``)."""
        if self.P:
            np.subtract(self.pos[:, self.pair_a], self.pos[:, self.pair_b], out=self.delta)
            d2 = np.einsum("wpk,wpk->wp", self.delta, self.delta)
            np.sqrt(d2, out=self.dist)

    # -- the step --------------------------------------------------------------------------------
    def step(self, move: np.ndarray, say: np.ndarray | None) -> None:
        """Advance all worlds one step.

        move: float ``[W, N, 5]`` soft movement vectors; say: float ``[W, N, dim_c]`` or None.
        Contact forces use the positions at the start of the step (cached pair geometry), as MPE.
        """
        ph = self.physics
        f = self._force
        np.matmul(move, self.act_to_force, out=f)
        if self.P:
            # Soft contact: F = c * delta/d * k*softplus((d_min - d)/k), summed per agent through the
            # incidence matrix (one matmul instead of a scatter over pairs).
            pen = self._pen
            np.subtract(self.pair_dmin, self.dist, out=pen)
            pen *= 1.0 / ph.contact_margin
            np.logaddexp(0.0, pen, out=pen)
            pen *= ph.contact_force * ph.contact_margin
            pen /= self.dist
            f += self.pair_inc @ (self.delta * pen[:, :, None])
        N = self.N
        vel, tmp = self.vel, self._tmp
        ap = self.pos[:, :N]
        if ph.convention == "mpe":
            vel *= 1.0 - ph.damping
            f *= ph.dt / self.mass[:, None]
            vel += f
            np.multiply(vel, ph.dt, out=tmp)
            ap += tmp
        else:
            np.multiply(vel, ph.dt, out=tmp)
            ap += tmp
            vel *= 1.0 - ph.damping
            f *= ph.dt / self.mass[:, None]
            vel += f
        if say is not None and not self.silent:
            self.comm[...] = say
        self.refresh()

    def touching(self) -> np.ndarray:
        """Contact cost per agent, float64 ``[W, N]`` (other agents + penalty per touched obstacle)."""
        if not self.P:
            return np.zeros((self.W, self.N))
        return (self.dist < self.pair_dmin).astype(np.float64) @ self.pair_touch
