"""Change-point schedules: which hidden world parameters (a *phase*) hold in which episode.

A schedule is plain data. The world asks it for the phase of an episode index at every reset
(an episode boundary) and configures all of its worlds with that phase; nothing changes inside
an episode. Agents are never told the phase or the change points.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

__all__ = ["ACTION_MAPS", "Phase", "Schedule", "paper_schedule", "OBSTACLE_AREA"]

ACTION_MAPS: dict[str, tuple[tuple[float, float], tuple[float, float]]] = {
    "identity": ((1.0, 0.0), (0.0, 1.0)),
    "rot90": ((0.0, -1.0), (1.0, 0.0)),
    "rot180": ((-1.0, 0.0), (0.0, -1.0)),
    "rot270": ((0.0, 1.0), (-1.0, 0.0)),
    "mirror_x": ((-1.0, 0.0), (0.0, 1.0)),
    "mirror_y": ((1.0, 0.0), (0.0, -1.0)),
}
"""``Phase.action_map`` names -> the 2x2 matrix M applied to an agent's action force ``u`` (column vector:
``u' = M u``): counter-clockwise rotations by 90, 180 and 270 degrees, and mirrors that flip the x or the y
component."""

OBSTACLE_AREA = 0.9
"""Obstacle centres are drawn uniformly inside ``[-OBSTACLE_AREA, OBSTACLE_AREA]^2`` (as MPE's simple_tag)."""


def _bad(field_name: str, value: Any, why: str) -> ValueError:
    return ValueError(f"{field_name} {why}, got {value!r}")


def _is_number(value: Any) -> bool:
    return isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(value, (bool, np.bool_))


def _check_number(name: str, value: Any, lo: float, strict: bool, what: str | None = None) -> None:
    """``value`` is a finite number ``> lo`` (strict) or ``>= lo``."""
    ok = _is_number(value) and math.isfinite(value) and (value > lo if strict else value >= lo)
    if not ok:
        raise _bad(name, value, f"must be {what or ('a finite number ' + ('> ' if strict else '>= ') + f'{lo:g}')}")


@dataclass(frozen=True)
class Phase:
    """Hidden parameters of the world between two change points."""

    n_obstacles: int = 0
    """Number of round, immovable, colliding obstacles present in this phase (>= 0)."""
    radius: float = 0.2
    """Obstacle radius (> 0); MPE's simple_tag obstacles are 0.2."""
    positions: tuple[tuple[float, float], ...] | None = None
    """Obstacle centres, one ``(x, y)`` per obstacle; ``None`` draws them once from the schedule's seed
    (inside ``[-0.9, 0.9]^2``, not overlapping each other)."""
    visible: bool = False
    """Whether agents observe the obstacles (relative position per obstacle slot). Hidden by default:
    agents must infer the change from experience."""
    contact_penalty: float = 1.0
    """Cost subtracted from an agent's reward r_i for each step it touches an obstacle (>= 0)."""
    obstacles_push_all: bool = True
    """True: obstacles push every agent (also communication agents, which pass through each other).
    False: they push only agents that collide with each other (navigation); the penalty still counts."""
    damping: float = 0.25
    """Change kind, dynamics: fraction of every agent's velocity lost per step, in [0, 1]; MPE's 0.25."""
    mass: float | tuple[float, ...] = 1.0
    """Change kind, dynamics: mass of every agent (> 0), or one mass per agent (a list as long as the
    scenario's agents); action and contact forces are divided by it; MPE's 1."""
    accel: float = 5.0
    """Change kind, dynamics: action-to-force gain of every agent (>= 0), MPE's ``sensitivity``: 5, what MPE
    uses when ``agent.accel`` is None, as it is in both scenarios."""
    max_speed: float | None = None
    """Change kind, dynamics: speed limit of every agent (> 0); a faster velocity is scaled down to it right
    after the force is added (MPE's rule); None = unlimited (both scenarios)."""
    landmark_range: float = 1.0
    """Change kind, landmarks: at every reset landmarks are drawn uniformly in ``landmark_offset +- landmark_range``
    per axis (>= 0); MPE's +-1 around the origin. Agents keep [-1, 1]^2."""
    landmark_offset: tuple[float, float] = (0.0, 0.0)
    """Change kind, landmarks: centre ``(x, y)`` of the square landmarks are drawn in."""
    collision_penalty: float = 1.0
    """Change kind, reward: cost to an agent for each other agent it touches in a step (>= 0); navigation's
    r_i has -1 per such collision, this weight replaces the 1. Communication agents never collide: keep 1."""
    disabled_agents: tuple[int, ...] = ()
    """Change kind, actuators: agents (indices) whose actions have no effect in this phase: no action force
    (damping and contact forces still act on them) and no message (a speaker's comm state stays 0). They
    still observe and are rewarded as usual."""
    action_map: str | tuple[str, ...] = "identity"
    """Change kind, actuators: the force an agent's move action produces is turned by a hidden map, one name
    for every agent or one per agent: ``identity``, ``rot90`` / ``rot180`` / ``rot270`` (counter-clockwise),
    ``mirror_x`` / ``mirror_y`` (flip that component). The action that pushed right now pushes where the map
    sends right (``rot90``: up); the size of the force, contact forces, observations and rewards are unchanged."""
    landmark_obs_offset: tuple[float, float] = (0.0, 0.0)
    """Change kind, sensors: every agent observes every landmark displaced by this hidden ``(dx, dy)`` from where
    it is (the relative landmark positions in the observation gain the offset); the landmarks themselves, the
    rewards (true distances) and everything else observed are unchanged. A stale policy drives confidently to
    the wrong place."""
    message_permutation: tuple[int, ...] | None = None
    """Change kind, communication channel (communication only): the listener hears symbol ``p[s]`` when its
    partner says ``s`` (a permutation of the ``dim_c`` = 10 say slots, ``heard[p[s]] = said[s]``), for both
    agents; what is said, the rewards and the rest of the observation are unchanged. None = heard as said."""
    goal_permutation: tuple[int, ...] | None = None
    """Change kind, goals (communication only): the colour → landmark map is permuted, colour ``c`` now names
    landmark ``p[c]`` (a permutation of the 3 landmarks): an agent whose partner must reach landmark ``g`` sees
    the colour ``c`` with ``p[c] = g``. Goals are drawn, rewarded and placed as before; only the colour that
    names them changes. None = colour c names landmark c."""

    def __post_init__(self) -> None:
        if isinstance(self.n_obstacles, bool) or not isinstance(self.n_obstacles, (int, np.integer)):
            raise _bad("Phase.n_obstacles", self.n_obstacles, "must be an int")
        if self.n_obstacles < 0:
            raise _bad("Phase.n_obstacles", self.n_obstacles, "must be >= 0")
        if not (isinstance(self.radius, (int, float)) and math.isfinite(self.radius) and self.radius > 0):
            raise _bad("Phase.radius", self.radius, "must be a finite number > 0")
        if not (
            isinstance(self.contact_penalty, (int, float))
            and math.isfinite(self.contact_penalty)
            and self.contact_penalty >= 0
        ):
            raise _bad("Phase.contact_penalty", self.contact_penalty, "must be a finite number >= 0")
        for name in ("visible", "obstacles_push_all"):
            if not isinstance(getattr(self, name), (bool, np.bool_)):
                raise _bad(f"Phase.{name}", getattr(self, name), "must be a bool")
        for name, lo, strict in (("damping", 0.0, False), ("accel", 0.0, False)):
            _check_number(f"Phase.{name}", getattr(self, name), lo, strict)
        mass = self.mass
        if isinstance(mass, (tuple, list, np.ndarray)):
            if len(mass) == 0 or not all(_is_number(m) and math.isfinite(m) and m > 0 for m in mass):
                raise _bad("Phase.mass", mass, "must be a finite number > 0 or a non-empty list of them, one per agent")
            object.__setattr__(self, "mass", tuple(float(m) for m in mass))
        else:
            _check_number("Phase.mass", mass, 0.0, True, "a finite number > 0 or a list of them, one per agent")
        if self.damping > 1:
            raise _bad("Phase.damping", self.damping, "must be in [0, 1]")
        if self.max_speed is not None:
            _check_number("Phase.max_speed", self.max_speed, 0.0, True, "a finite number > 0 or None")
        _check_number("Phase.landmark_range", self.landmark_range, 0.0, False)
        _check_number("Phase.collision_penalty", self.collision_penalty, 0.0, False)
        offset = self.landmark_offset
        if (
            isinstance(offset, (str, bytes))
            or not isinstance(offset, (tuple, list, np.ndarray))
            or len(offset) != 2
            or not all(_is_number(v) and math.isfinite(v) for v in offset)
        ):
            raise _bad("Phase.landmark_offset", offset, "must be a pair (x, y) of finite numbers")
        object.__setattr__(self, "landmark_offset", (float(offset[0]), float(offset[1])))
        disabled = self.disabled_agents
        if isinstance(disabled, (str, bytes)) or not isinstance(disabled, (tuple, list, np.ndarray)):
            raise _bad("Phase.disabled_agents", disabled, "must be a list of agent indices")
        if not all(
            not isinstance(i, (bool, np.bool_)) and isinstance(i, (int, np.integer)) and i >= 0 for i in disabled
        ):
            raise _bad("Phase.disabled_agents", disabled, "must hold agent indices (ints >= 0)")
        if len(set(int(i) for i in disabled)) != len(disabled):
            raise _bad("Phase.disabled_agents", disabled, "must not name an agent twice")
        object.__setattr__(self, "disabled_agents", tuple(sorted(int(i) for i in disabled)))
        amap = self.action_map
        names = [amap] if isinstance(amap, str) else amap
        if (
            isinstance(names, (bytes, dict))
            or not isinstance(names, (tuple, list))
            or not names
            or not all(isinstance(n, str) and n in ACTION_MAPS for n in names)
        ):
            raise _bad(
                "Phase.action_map", amap, f"must be one of {', '.join(ACTION_MAPS)} or a list of them, one per agent"
            )
        object.__setattr__(self, "action_map", amap if isinstance(amap, str) else tuple(names))
        off = self.landmark_obs_offset
        if (
            isinstance(off, (str, bytes))
            or not isinstance(off, (tuple, list, np.ndarray))
            or len(off) != 2
            or not all(_is_number(v) and math.isfinite(v) for v in off)
        ):
            raise _bad("Phase.landmark_obs_offset", off, "must be a pair (dx, dy) of finite numbers")
        object.__setattr__(self, "landmark_obs_offset", (float(off[0]), float(off[1])))
        for name in ("message_permutation", "goal_permutation"):
            perm = getattr(self, name)
            if perm is None:
                continue
            if (
                isinstance(perm, (str, bytes))
                or not isinstance(perm, (tuple, list, np.ndarray))
                or not all(not isinstance(i, (bool, np.bool_)) and isinstance(i, (int, np.integer)) for i in perm)
                or sorted(int(i) for i in perm) != list(range(len(perm)))
            ):
                raise _bad(f"Phase.{name}", perm, "must be a permutation of 0..n-1 (a list of distinct ints) or None")
            object.__setattr__(self, name, tuple(int(i) for i in perm))
        if self.positions is not None:
            try:
                arr = np.asarray(self.positions, dtype=np.float64).reshape(-1, 2)
            except (TypeError, ValueError):
                raise _bad("Phase.positions", self.positions, "must be a sequence of (x, y) pairs") from None
            if arr.shape[0] != self.n_obstacles or np.asarray(self.positions).size != 2 * self.n_obstacles:
                raise _bad(
                    "Phase.positions", self.positions, f"must hold exactly n_obstacles={self.n_obstacles} (x, y) pairs"
                )
            if not np.all(np.isfinite(arr)):
                raise _bad("Phase.positions", self.positions, "must be finite")
            # Normalise to a hashable tuple of float pairs so that the phase stays frozen plain data.
            object.__setattr__(self, "positions", tuple((float(x), float(y)) for x, y in arr))

    def to_dict(self) -> dict[str, Any]:
        """Plain-data view (JSON/YAML friendly)."""
        return {
            "n_obstacles": int(self.n_obstacles),
            "radius": float(self.radius),
            "positions": None if self.positions is None else [list(p) for p in self.positions],
            "visible": bool(self.visible),
            "contact_penalty": float(self.contact_penalty),
            "obstacles_push_all": bool(self.obstacles_push_all),
            "damping": float(self.damping),
            "mass": list(self.mass) if isinstance(self.mass, tuple) else float(self.mass),
            "accel": float(self.accel),
            "max_speed": None if self.max_speed is None else float(self.max_speed),
            "landmark_range": float(self.landmark_range),
            "landmark_offset": list(self.landmark_offset),
            "collision_penalty": float(self.collision_penalty),
            "disabled_agents": list(self.disabled_agents),
            "action_map": self.action_map if isinstance(self.action_map, str) else list(self.action_map),
            "landmark_obs_offset": list(self.landmark_obs_offset),
            "message_permutation": None if self.message_permutation is None else list(self.message_permutation),
            "goal_permutation": None if self.goal_permutation is None else list(self.goal_permutation),
        }

    def action_matrices(self, n_agents: int) -> np.ndarray | None:
        """The per-agent maps ``M [n_agents, 2, 2]`` of ``action_map`` (``u' = M u``), or None when every agent's is
        the identity."""
        names = [self.action_map] * n_agents if isinstance(self.action_map, str) else list(self.action_map)
        if len(names) != n_agents:
            raise ValueError(f"action_map gives {len(names)} per-agent maps for {n_agents} agents")
        if all(n == "identity" for n in names):
            return None
        return np.asarray([ACTION_MAPS[n] for n in names], dtype=np.float64)

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> Phase:
        """Inverse of :meth:`to_dict`; unknown keys raise ValueError."""
        known = {f for f in cls.__dataclass_fields__}
        extra = set(d) - known
        if extra:
            raise _bad("Phase", sorted(extra), f"has unknown keys (valid: {sorted(known)})")
        d = dict(d)
        if d.get("positions") is not None:
            d["positions"] = tuple(tuple(p) for p in d["positions"])
        for name in ("landmark_offset", "disabled_agents", "action_map", "landmark_obs_offset"):
            if isinstance(d.get(name), list):
                d[name] = tuple(d[name])
        for name in ("message_permutation", "goal_permutation"):
            if isinstance(d.get(name), list):
                d[name] = tuple(d[name])
        return cls(**d)


def _default_phases() -> tuple[Phase, ...]:
    return (Phase(),)


@dataclass(frozen=True)
class Schedule:
    """Piecewise-constant phases over episode indices.

    Phase ``k`` holds for episodes ``change_points[k-1] <= e < change_points[k]`` (with
    ``change_points[-1] = 0`` and ``change_points[K] = inf``).
    """

    change_points: tuple[int, ...] = ()
    """Episode indices at which a new phase starts; strictly increasing positive ints."""
    phases: tuple[Phase, ...] = field(default_factory=_default_phases)
    """The phases, ``len(change_points) + 1`` of them."""
    seed: int = 0
    """Seed from which obstacle positions not given explicitly are drawn (once per phase)."""
    _cp_array: np.ndarray = field(init=False, repr=False, compare=False)
    """The change points as an int64 array (for searchsorted); derived in ``__post_init__``."""
    _positions_cache: dict = field(init=False, repr=False, compare=False)
    """Drawn obstacle positions per phase; derived lazily."""

    def __post_init__(self) -> None:
        cps = tuple(self.change_points)
        for c in cps:
            if isinstance(c, bool) or not isinstance(c, (int, np.integer)):
                raise _bad("Schedule.change_points", self.change_points, "must hold ints")
        if any(c <= 0 for c in cps):
            raise _bad("Schedule.change_points", self.change_points, "must be positive")
        if any(b <= a for a, b in zip(cps, cps[1:])):
            raise _bad("Schedule.change_points", self.change_points, "must be strictly increasing")
        phases = tuple(self.phases)
        if not all(isinstance(p, Phase) for p in phases):
            raise _bad("Schedule.phases", self.phases, "must hold Phase objects")
        if len(phases) != len(cps) + 1:
            raise _bad(
                "Schedule.phases",
                f"{len(phases)} phases",
                f"must have len(change_points) + 1 = {len(cps) + 1} entries",
            )
        if isinstance(self.seed, bool) or not isinstance(self.seed, (int, np.integer)) or self.seed < 0:
            raise _bad("Schedule.seed", self.seed, "must be an int >= 0")
        object.__setattr__(self, "change_points", tuple(int(c) for c in cps))
        object.__setattr__(self, "phases", phases)
        object.__setattr__(self, "_cp_array", np.asarray(cps, dtype=np.int64))
        object.__setattr__(self, "_positions_cache", {})

    # -- queries ---------------------------------------------------------------------------------
    def phase_at(self, episode: int) -> int:
        """Index of the phase that holds in ``episode`` (0-based episode index >= 0)."""
        if episode < 0:
            raise _bad("episode", episode, "must be >= 0")
        return int(np.searchsorted(self._cp_array, episode, side="right"))

    def phase(self, episode: int) -> Phase:
        """The :class:`Phase` that holds in ``episode``."""
        return self.phases[self.phase_at(episode)]

    def first_episode(self, phase_index: int) -> int:
        """First episode index of phase ``phase_index``."""
        if not 0 <= phase_index < len(self.phases):
            raise _bad("phase_index", phase_index, f"must be in [0, {len(self.phases) - 1}]")
        return 0 if phase_index == 0 else self.change_points[phase_index - 1]

    @property
    def max_obstacles(self) -> int:
        """Largest obstacle count over the phases (the number of obstacle slots a world keeps)."""
        return max(p.n_obstacles for p in self.phases)

    @property
    def any_visible(self) -> bool:
        """Whether some phase shows obstacles in observations (then obs carry ``max_obstacles`` slots)."""
        return any(p.visible and p.n_obstacles > 0 for p in self.phases)

    def obstacle_positions(self, phase_index: int) -> np.ndarray:
        """Obstacle centres of a phase, float64 ``[n_obstacles, 2]``.

        Explicit ``Phase.positions`` are returned as given; otherwise they are drawn once from
        ``(seed, phase_index)`` uniformly in ``[-0.9, 0.9]^2`` with rejection of overlaps
        (centre distance < 2 * radius), so the layout is the same for every world and every reset.
        """
        ph = self.phases[phase_index]
        if ph.positions is not None:
            return np.asarray(ph.positions, dtype=np.float64).reshape(-1, 2)
        cache: dict[int, np.ndarray] = self._positions_cache  # type: ignore[attr-defined]
        if phase_index not in cache:
            rng = np.random.default_rng([int(self.seed), int(phase_index)])
            pts: list[np.ndarray] = []
            tries = 0
            while len(pts) < ph.n_obstacles:
                p = rng.uniform(-OBSTACLE_AREA, OBSTACLE_AREA, 2)
                tries += 1
                if all(np.hypot(*(p - q)) >= 2 * ph.radius for q in pts):
                    pts.append(p)
                elif tries > 10_000:
                    raise _bad("Phase.n_obstacles", ph.n_obstacles, f"too many to place with radius {ph.radius}")
            cache[phase_index] = np.asarray(pts, dtype=np.float64).reshape(-1, 2)
        return cache[phase_index].copy()

    # -- construction ------------------------------------------------------------------------------
    @classmethod
    def stationary(cls, phase: Phase | None = None, seed: int = 0) -> Schedule:
        """A schedule with one phase forever (the standard scenarios)."""
        return cls((), (phase or Phase(),), seed)

    @classmethod
    def random(
        cls,
        hazard: float,
        n_episodes: int,
        seed: int,
        phases: Sequence[Phase] = (Phase(0), Phase(2)),
    ) -> Schedule:
        """Random change points: every episode ``1 <= e < n_episodes`` starts a new phase with
        probability ``hazard`` (independently), reproducible from ``seed``.

        The phases cycle through ``phases`` (default: no obstacles, then two hidden obstacles).
        """
        if not (isinstance(hazard, (int, float)) and 0 <= hazard <= 1):
            raise _bad("hazard", hazard, "must be a probability in [0, 1]")
        if not isinstance(n_episodes, (int, np.integer)) or n_episodes < 1:
            raise _bad("n_episodes", n_episodes, "must be an int >= 1")
        phases = tuple(phases)
        if not phases:
            raise _bad("phases", phases, "must not be empty")
        rng = np.random.default_rng(int(seed))
        draws = rng.random(max(int(n_episodes) - 1, 0)) < hazard
        cps = tuple(int(e) for e in np.flatnonzero(draws) + 1)
        return cls(cps, tuple(phases[k % len(phases)] for k in range(len(cps) + 1)), int(seed))

    def scaled(self, f: float) -> Schedule:
        """The same schedule with change points scaled by ``f`` (rounded, >= 1, kept strictly increasing)."""
        if not (isinstance(f, (int, float)) and f > 0 and math.isfinite(f)):
            raise _bad("f", f, "must be a finite number > 0")
        out: list[int] = []
        for c in self.change_points:
            v = max(int(round(c * f)), 1, (out[-1] + 1) if out else 1)
            out.append(v)
        return replace(self, change_points=tuple(out))

    def to_dict(self) -> dict[str, Any]:
        """Plain-data view (JSON/YAML friendly)."""
        return {
            "change_points": list(self.change_points),
            "phases": [p.to_dict() for p in self.phases],
            "seed": int(self.seed),
        }

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> Schedule:
        """Inverse of :meth:`to_dict`."""
        extra = set(d) - {"change_points", "phases", "seed"}
        if extra:
            raise _bad("Schedule", sorted(extra), "has unknown keys (valid: change_points, phases, seed)")
        return cls(
            tuple(d.get("change_points", ())),
            tuple(Phase.from_dict(p) for p in d.get("phases", [Phase().to_dict()])),
            int(d.get("seed", 0)),
        )


PAPER_CHANGE_POINTS = {"navigation-ns": (40_000, 60_000), "communication-ns": (20_000, 30_000)}
"""The paper's change points: two hidden obstacles appear at the first and vanish at the second."""


def paper_schedule(scenario: str, seed: int = 0) -> Schedule:
    """The paper's non-stationary schedule for ``navigation-ns`` or ``communication-ns``:
    phases (no obstacles, two hidden obstacles of radius 0.2 costing 1 per step of contact, no obstacles)."""
    if scenario not in PAPER_CHANGE_POINTS:
        raise _bad("scenario", scenario, f"has no paper schedule (valid: {sorted(PAPER_CHANGE_POINTS)})")
    return Schedule(PAPER_CHANGE_POINTS[scenario], (Phase(0), Phase(2), Phase(0)), seed)
