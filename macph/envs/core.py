"""Batched particle world: W independent MPE worlds stepped in lockstep.

State is structure-of-arrays over a leading world axis; the step is a fixed sequence of about
thirty vectorised numpy operations (no Python loops over worlds or entities). Entity order is
``agents (N) | landmarks (L) | obstacle slots (K)``, as MPE's ``world.entities`` (agents first).

Layout, chosen for speed: internally the world axis is the *last* axis (``Pp [2, E, W]``: axis,
entity, world), so every elementwise operation and every reduction over agents runs numpy's inner
loop over all W worlds at once instead of over 2-vectors or a handful of entities (which is what
dominates numpy's cost for thousands of tiny worlds). ``pos [W, E, 2]``, ``vel [W, N, 2]`` and
``comm [W, N, dim_c]`` are transposed views for callers that want the usual layout.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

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


@dataclass(frozen=True)
class _View:
    """Pickled stand-in for an array attribute that is a view of another attribute of the object."""

    owner: str
    offset: int
    shape: tuple
    strides: tuple
    dtype: np.dtype


class KeepsViews:
    """Pickling that keeps views as views.

    The world and the scenarios preallocate state arrays and keep reshaped/transposed views of them
    for the hot path. Plain pickling copies each view into an independent array, so an unpickled world
    would write to one array and read another. This stores each view as (owner attribute, offset,
    shape, strides) and rebuilds it on the owner's new buffer.
    """

    def __getstate__(self) -> dict:
        owners = {id(v): k for k, v in self.__dict__.items() if isinstance(v, np.ndarray) and v.base is None}
        state: dict[str, Any] = {}
        for k, v in self.__dict__.items():
            if isinstance(v, np.ndarray) and v.base is not None:
                base = v.base
                while isinstance(base, np.ndarray) and base.base is not None:
                    base = base.base
                name = owners.get(id(base))
                if name is None:  # a view of a temporary nobody else holds: a copy is the same
                    state[k] = v
                    continue
                off = v.__array_interface__["data"][0] - base.__array_interface__["data"][0]
                state[k] = _View(name, off, v.shape, v.strides, v.dtype)
            else:
                state[k] = v
        return state

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update({k: v for k, v in state.items() if not isinstance(v, _View)})
        for k, v in state.items():
            if isinstance(v, _View):
                owner = self.__dict__[v.owner]
                self.__dict__[k] = np.ndarray(v.shape, v.dtype, buffer=owner, offset=v.offset, strides=v.strides)


class BatchedWorld(KeepsViews):
    """W lockstep worlds of N movable agents, L landmarks and K obstacle slots.

    State (float64, world axis last):
      * ``Pp [2, E, W]`` positions of all entities (E = N + L + K); only agents move.
        ``pos [W, E, 2]`` is a view of it.
      * ``Vp [2, N, W]`` agent velocities (landmarks and obstacles are immovable);
        ``vel [W, N, 2]`` is a view of it.
      * ``Cp [dim_c, N, W]`` communication states (the last say vector; zeros when silent);
        ``comm [W, N, dim_c]`` is a view of it.
    Shared by all worlds: ``size [E]``, ``mass [N]``, ``collide [E]`` (bool), ``obstacle_active [K]``, and
    the change kinds a phase may set (:meth:`set_dynamics`, :meth:`set_action_map`, :meth:`set_landmark_area`,
    ``collision_penalty``): ``damping``, ``sensitivity``, ``max_speed``, ``disabled [N]`` (bool),
    ``landmark_range``, ``landmark_offset``. Their defaults are MPE's, and with them the step does exactly
    the arithmetic it did before they existed.
    Geometry cached after every move (``refresh``): ``rel [2, E, N, W]`` = pos_e - pos_i per axis,
    ``d2`` and ``dist [E, N, W]`` (squared) distances between entity e and agent i.
    Contact pairs (unique (agent a, entity b) pairs that push) and touch pairs (that cost reward)
    are precomputed index arrays, rebuilt (``set_pairs``) only at an episode boundary.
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
        E = N + L + K
        self.W, self.N, self.L, self.K, self.E = W, N, L, K, E
        self.dim_c = dim_c
        self.physics = physics
        self.silent = silent
        self.agents_collide = agents_collide
        self.Pp = np.zeros((2, E, W))
        self.Vp = np.zeros((2, N, W))
        self.Cp = np.zeros((dim_c, N, W))
        self.size = np.concatenate([np.full(N, agent_size), np.full(L, 0.05), np.full(K, 0.2)])
        self.collide = np.concatenate([np.full(N, agents_collide), np.zeros(L, bool), np.zeros(K, bool)])
        self.obstacle_active = np.zeros(K, bool)
        self.obstacle_penalty = 1.0
        self.obstacles_push_all = True
        self.collision_penalty = 1.0
        """Reward cost to an agent per other agent it touches (navigation's 1); set before :meth:`set_pairs`."""
        self.landmark_range = 1.0
        """Landmarks are placed uniformly in ``landmark_offset +- landmark_range`` per axis (MPE: +-1)."""
        self.landmark_offset = (0.0, 0.0)
        """Centre ``(x, y)`` of the landmark square."""
        self.set_dynamics(physics.damping, 1.0, physics.sensitivity, None, (), pairs=False)
        self.set_action_map(None)
        self.rel = np.zeros((2, E, N, W))
        self.d2 = np.zeros((E, N, W))
        self.dist = np.zeros((E, N, W))
        self._sq = np.zeros((2, E, N, W))
        self._make_views()
        self._dv = np.zeros((2, N, W))
        self._tmp = np.zeros((2, N, W))
        self.set_pairs()

    def _make_views(self) -> None:
        """(Re)create the views that alias the state arrays (pickling would turn them into copies)."""
        E, N, W = self.E, self.N, self.W
        self.pos = self.Pp.transpose(2, 1, 0)
        self.vel = self.Vp.transpose(2, 1, 0)
        self.comm = self.Cp.transpose(2, 1, 0)
        self._rel_flat = self.rel.reshape(2, E * N, W)
        self.d2_flat = self.d2.reshape(E * N, W)
        self._dist_flat = self.dist.reshape(E * N, W)

    def __setstate__(self, state: dict) -> None:
        super().__setstate__(state)
        if "damping" not in self.__dict__:  # a world pickled before the change kinds existed: MPE's values
            self.collision_penalty = 1.0
            self.landmark_range, self.landmark_offset = 1.0, (0.0, 0.0)
            self.set_dynamics(self.physics.damping, 1.0, self.physics.sensitivity, None, (), pairs=False)
        if "act_map" not in self.__dict__:  # pickled before action maps existed
            self.set_action_map(None)

    # -- configuration (episode boundaries only) -----------------------------------------------
    def set_dynamics(
        self,
        damping: float,
        mass: float | tuple[float, ...],
        accel: float,
        max_speed: float | None,
        disabled: tuple[int, ...] | list[int] = (),
        pairs: bool = True,
    ) -> None:
        """Dynamics of every agent in every world: velocity ``damping``, ``mass`` (one for all or one per agent), action-to-force gain
        ``accel`` (MPE's sensitivity), ``max_speed`` (None = unlimited) and the ``disabled`` agents, whose
        actions have no effect (no action force, no message). ``pairs``: rebuild the contact pairs, whose
        forces depend on the mass (off only while the world is being built)."""
        N, ph = self.N, self.physics
        dead = np.zeros(N, bool)
        dead[list(disabled)] = True
        self.damping = float(damping)
        self._keep = 1.0 - self.damping
        """Velocity kept per step, ``1 - damping``."""
        self.sensitivity = float(accel)
        self.max_speed = None if max_speed is None else float(max_speed)
        self.disabled = dead
        self._disabled_idx = np.flatnonzero(dead)
        m = np.asarray(mass, dtype=np.float64)
        if m.ndim and m.shape != (N,):
            raise ValueError(f"mass gives {m.size} per-agent values for {N} agents")
        self.mass = np.full(N, float(m)) if m.ndim == 0 else m.copy()
        # Action vector -> force: u = sensitivity * sign * (a1 - a2, a3 - a4).
        A = np.zeros((5, 2))
        sign = 1.0 if ph.convention == "mpe" else -1.0
        A[1, 0], A[2, 0], A[3, 1], A[4, 1] = sign, -sign, sign, -sign
        self.act_to_force = A * self.sensitivity
        """``[5, 2]``: u_i = a_i[:5] @ act_to_force (for reference; the step uses the planar form)."""
        # dv[k] = A_dt[k] @ a[:5] (dt folded in): one matmul maps every agent's action of every world.
        self._A_dt = np.ascontiguousarray(self.act_to_force.T * ph.dt)  # [2, 5]
        self._inv_mass = (1.0 / self.mass)[:, None]  # [N, 1]
        self._unit_mass = bool(np.all(self.mass == 1.0))
        # Per-agent factor on the action's velocity change: 1 / mass, 0 for a disabled agent; None = all 1.
        scale = self._inv_mass * ~dead[:, None]
        self._act_scale = None if (self._unit_mass and not dead.any()) else scale
        if pairs:
            self.set_pairs()

    def set_action_map(self, maps: np.ndarray | None) -> None:
        """Turn every agent's action force by its hidden map ``maps [N, 2, 2]`` (``u' = M_i u``; None = as MPE).
        Only the force the action produces is turned, after its gain and mass: contact forces, damping and the
        speed cap are unchanged (``Phase.action_map``)."""
        if maps is None:
            self.act_map = None
            return
        m = np.asarray(maps, dtype=np.float64)
        if m.shape != (self.N, 2, 2):
            raise ValueError(f"action maps must be [N={self.N}, 2, 2], got {m.shape}")
        self.act_map = m.copy()
        """``[N, 2, 2]``: agent i's action force is ``act_map[i] @ u`` (None: untouched)."""
        self._map = m.transpose(1, 2, 0)[:, :, :, None].copy()  # [2, 2, N, 1]: broadcasts over worlds

    def set_landmark_area(self, landmark_range: float, offset: tuple[float, float]) -> None:
        """Where resets place landmarks: uniformly in ``offset +- landmark_range`` per axis."""
        self.landmark_range = float(landmark_range)
        self.landmark_offset = (float(offset[0]), float(offset[1]))

    def set_obstacles(self, positions: np.ndarray, radius: float, penalty: float, push_all: bool) -> None:
        """Activate the first ``len(positions)`` obstacle slots at ``positions [k, 2]`` in every world."""
        N, L, k = self.N, self.L, len(positions)
        if k > self.K:
            raise ValueError(f"n_obstacles must be <= {self.K} obstacle slots, got {k}")
        self.obstacle_active[:] = False
        self.obstacle_active[:k] = True
        self.Pp[:, N + L :, :] = 0.0
        if k:
            self.Pp[:, N + L : N + L + k, :] = np.asarray(positions, dtype=np.float64).T[:, :, None]
        self.size[N + L :] = radius
        self.obstacle_penalty = float(penalty)
        self.obstacles_push_all = bool(push_all)
        self.collide[N + L :] = self.obstacle_active
        self.set_pairs()

    def set_pairs(self) -> None:
        """Precompute the contact and touch pair lists.

        Push pairs: agent-agent (a < b) when agents collide; agent-active-obstacle when
        ``obstacles_push_all`` or agents collide. Touch pairs (reward cost): agent-agent when agents
        collide (cost 1 to each side), agent-active-obstacle always (the phase's contact penalty
        to the agent).
        """
        N, L = self.N, self.L
        obstacles = [N + L + int(k) for k in np.flatnonzero(self.obstacle_active)]
        aa = [(a, b) for a in range(N) for b in range(a + 1, N)] if self.agents_collide else []
        ao = [(a, b) for a in range(N) for b in obstacles]
        push = aa + (ao if (self.obstacles_push_all or self.agents_collide) else [])
        touch = aa + ao
        ph = self.physics
        self.P = len(push)
        # Flat row of (entity b, agent a) in the [E * N, W] geometry: rel there is pos_b - pos_a.
        self._push_flat = np.asarray([b * N + a for a, b in push], dtype=np.int64)
        self._push_dmin = np.asarray([self.size[a] + self.size[b] for a, b in push])[:, None]
        # dv on agent a from pair (a, b) is -rel * mag * dt / m_a; on agent b it is the opposite.
        inc = np.zeros((N, self.P))
        for p, (a, b) in enumerate(push):
            inc[a, p] = -ph.dt / self.mass[a]
            if b < N:
                inc[b, p] = ph.dt / self.mass[b]
        self._push_inc = inc * (ph.contact_force * ph.contact_margin)
        self.T = len(touch)
        self._touch_flat = np.asarray([b * N + a for a, b in touch], dtype=np.int64)
        self._touch_dmin = np.asarray([self.size[a] + self.size[b] for a, b in touch])[:, None]
        cost = np.zeros((N, self.T))
        for p, (a, b) in enumerate(touch):
            if b < N:
                cost[a, p] = cost[b, p] = self.collision_penalty
            else:
                cost[a, p] = self.obstacle_penalty
        self._touch_cost = cost
        self._touch_cost_total = cost.sum(axis=0)  # [T]: cost of pair p summed over both agents
        self.refresh()

    def refresh(self) -> None:
        """Recompute the cached geometry ``rel``, ``d2``, ``dist`` from ``Pp`` (after any move)."""
        P, N = self.Pp, self.N
        np.subtract(P[:, :, None, :], P[:, None, :N, :], out=self.rel)
        np.multiply(self.rel, self.rel, out=self._sq)
        np.add(self._sq[0], self._sq[1], out=self.d2)
        np.sqrt(self.d2, out=self.dist)

    # -- the step --------------------------------------------------------------------------------
    def step(self, move: np.ndarray, say: np.ndarray | None) -> None:
        """Advance all worlds one step.

        move: float ``[W, N, >=5]`` soft movement vectors (entries 0..4 used); say: float
        ``[W, N, dim_c]`` or None. Contact forces use the positions at the start of the step
        (the cached geometry), as MPE.
        """
        ph = self.physics
        dv = self._dv
        if ph.convention == "mpe":
            np.matmul(self._A_dt, move.T[:5].reshape(5, -1), out=dv.reshape(2, -1))
            if self._act_scale is not None:
                dv *= self._act_scale
        else:
            # mpe2's own arithmetic and rounding: u = float32(a2 - a1, a4 - a3) (its actions are
            # float32), then u * sensitivity, / mass, * dt in float64 (docs/design-choices.md §Physics).
            m = move.T[:5].astype(np.float32, copy=False)  # [5, N, W]
            np.subtract(m[2], m[1], out=dv[0], dtype=np.float32, casting="unsafe")
            np.subtract(m[4], m[3], out=dv[1], dtype=np.float32, casting="unsafe")
            dv *= self.sensitivity
            if self._act_scale is not None:
                dv *= self._act_scale
            dv *= ph.dt
        if self.act_map is not None:  # a phase's hidden action map turns the action's velocity change
            d0, d1 = dv[0].copy(), dv[1]
            M = self._map
            dv[0] = M[0, 0] * d0 + M[0, 1] * d1
            dv[1] = M[1, 0] * d0 + M[1, 1] * d1
        if self.P:
            # Soft contact over the precomputed pairs: |F| = c * k * softplus((d_min - d) / k),
            # along pos_a - pos_b; summed per agent through the incidence matrix.
            d = self._dist_flat[self._push_flat]  # [P, W]
            mag = np.subtract(self._push_dmin, d)
            mag *= 1.0 / ph.contact_margin
            np.logaddexp(0.0, mag, out=mag)
            mag /= d  # the constant c * k is folded into the incidence matrix
            fp = self._rel_flat[:, self._push_flat]  # [2, P, W] = pos_b - pos_a
            fp *= mag
            dv += self._push_inc @ fp
        Vp, Pa, tmp = self.Vp, self.Pp[:, : self.N], self._tmp
        if ph.convention == "mpe":
            # Semi-implicit Euler: damp, add the force, cap the speed, then move with the new velocity.
            Vp *= self._keep
            Vp += dv
            if self.max_speed is not None:
                self._cap_speed()
            np.multiply(Vp, ph.dt, out=tmp)
            Pa += tmp
        else:
            # mpe2 v3: move with the old velocity first.
            np.multiply(Vp, ph.dt, out=tmp)
            Pa += tmp
            Vp *= self._keep
            Vp += dv
            if self.max_speed is not None:
                self._cap_speed()
        if say is not None and not self.silent:
            self.Cp[...] = say.T
            if self._disabled_idx.size:
                self.Cp[:, self._disabled_idx] = 0.0
        self.refresh()

    def _cap_speed(self) -> None:
        """MPE's speed limit: a velocity faster than ``max_speed`` becomes ``v / |v| * max_speed``."""
        Vp = self.Vp
        speed = np.sqrt(np.square(Vp[0]) + np.square(Vp[1]))  # [N, W]
        over = speed > self.max_speed
        if over.any():
            Vp[:, over] = Vp[:, over] / speed[over] * self.max_speed

    def touching(self) -> np.ndarray:
        """Contact cost per agent, float64 ``[N, W]`` (other agents touching + penalty per touched obstacle)."""
        if not self.T:
            return np.zeros((self.N, self.W))
        touch = self._dist_flat[self._touch_flat] < self._touch_dmin  # [T, W]
        return self._touch_cost @ touch

    def touching_total(self) -> np.ndarray:
        """Contact cost summed over agents, float64 ``[W]`` (what the team reward subtracts)."""
        if not self.T:
            return np.zeros(self.W)
        touch = self._dist_flat[self._touch_flat] < self._touch_dmin  # [T, W]
        return self._touch_cost_total @ touch
