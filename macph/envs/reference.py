"""Scripted reference policies for the built-in scenarios: a floor, a ceiling and the score between.

These are *policies*, not learners: fixed rules that read the batched world (privileged information
where a rule says so) and return soft action vectors of the kind :meth:`VecEnv.step` takes. Reports
use them to put a learned score beside its floor (:class:`RandomPolicy`, :class:`NoopPolicy`) and a
scripted reference (:class:`ScriptedNavigation`, :class:`ScriptedCommunication`,
:class:`OracleCommunication`), as the normalised score ``(score - random) / (scripted - random)``
(:func:`normalised_score`). ``docs/references.md`` says how each works and how the gains were tuned;
``results/references/`` holds the measured numbers.

Interface (every policy):

* ``reset(env)`` at each episode start (after ``env.reset``): policies with per-episode state (the
  navigation assignment) compute it here; the others do nothing.
* ``act(env, obs=None) -> float32 [W, N, act_dim]``: the actions for the current state of every world.
  ``obs`` is the observation ``env.reset`` / ``env.step`` returned (read by the policies that decode
  observations; ``env.observe()`` is used when it is not given).

Policies only read ``env.world`` (positions, velocities, the action-to-force matrix), ``env.scenario``
(goals, partner) and observations; they never change the env. Everything is vectorised over worlds W
and agents N (the per-step path has no Python loop over worlds).

Action vectors. The move head is ``[noop, +x, -x, +y, -y]``: the force is ``u = a[:5] @ act_to_force``,
i.e. ``sensitivity * sign * (a1 - a2, a3 - a4)`` with ``sign = +1`` under the ``mpe`` convention and
``-1`` under ``pettingzoo`` (``core.BatchedWorld``). The controllers compute a desired force in action
units (``|u| <= 1`` per axis is full force), saturate it preserving its direction, and write it as
non-negative entries in the set named by ``action_set``:

* ``"simplex"`` (default): ``a[:5] >= 0`` and ``sum(a[:5]) = 1`` (the no-op entry takes the rest), the
  set a per-head softmax (the project's actors, Gumbel-softmax or greedy) can output, so the reference
  asks for nothing a learned policy could not do. Then ``|u_x| + |u_y| <= 1``.
* ``"box"``: every entry in ``[0, 1]`` independently, ``a0 = 0`` (``|u_x|, |u_y| <= 1``; up to √2 more
  force on a diagonal than a softmax policy can produce).
"""

from __future__ import annotations

import itertools
import math
from pathlib import Path
from typing import Any

import numpy as np

from .scenarios import LANDMARK_COLORS, Communication
from .vec_env import VecEnv, make_vec_env

__all__ = [
    "ACTION_SETS",
    "NAV_GAINS",
    "COMM_GAINS",
    "Policy",
    "RandomPolicy",
    "NoopPolicy",
    "ScriptedNavigation",
    "ScriptedCommunication",
    "OracleCommunication",
    "assign_landmarks",
    "pd_force",
    "force_to_action",
    "action_sign",
    "rollout",
    "evaluate",
    "evaluate_phases",
    "tune_gains",
    "measure",
    "load_references",
    "references_path",
    "measure_suite",
    "reference_levels",
    "TUNING_SEED",
    "EVALUATION_SEED",
    "mean_ci",
    "normalised_score",
]

ACTION_SETS = ("simplex", "box")

NAV_GAINS = {"mpe": (18.0, 1.75), "pettingzoo": (12.0, 2.5)}
"""``(kp, kd)`` of the navigation PD controller per convention, tuned on the tuning seed set
(``tune_gains``, docs/references.md)."""
COMM_GAINS = {"mpe": (12.0, 1.25), "pettingzoo": (12.0, 2.5)}
"""``(kp, kd)`` of the communication PD controller (scripted and oracle) per convention, tuned likewise."""


# -- controller pieces ---------------------------------------------------------------------------------
def action_sign(env: VecEnv) -> float:
    """``+1`` when action entry 1 pushes towards +x (``mpe``), ``-1`` when it pushes towards -x (``pettingzoo``).

    Read from the world's action-to-force matrix, so it follows the env whatever its convention."""
    return float(np.sign(env.world.act_to_force[1, 0]))


def pd_force(delta: np.ndarray, vel: np.ndarray, kp: float, kd: float) -> np.ndarray:
    """Desired force in action units, ``kp * delta - kd * vel`` (``delta = target - position``), ``[..., 2]``.

    Zero for an agent at rest exactly at its target."""
    return kp * np.asarray(delta, dtype=np.float64) - kd * np.asarray(vel, dtype=np.float64)


def force_to_action(u: np.ndarray, sign: float = 1.0, action_set: str = "simplex") -> np.ndarray:
    """Write desired forces ``u [..., 2]`` (action units) as move vectors ``[..., 5]``.

    The force is first saturated preserving its direction (``simplex``: scaled onto ``|u_x| + |u_y| <= 1``;
    ``box``: onto ``max(|u_x|, |u_y|) <= 1``), then split into the non-negative pairs
    ``a1 - a2 = sign * u_x``, ``a3 - a4 = sign * u_y``. ``simplex`` puts the rest in the no-op entry so the
    vector sums to 1; ``box`` leaves ``a0 = 0``. A zero force is the one-hot no-op (``simplex``) or all
    zeros (``box``): no force either way.
    """
    if action_set not in ACTION_SETS:
        raise ValueError(f"action_set must be one of {ACTION_SETS}, got {action_set!r}")
    u = np.asarray(u, dtype=np.float64)
    if action_set == "simplex":
        norm = np.abs(u).sum(axis=-1, keepdims=True)
    else:
        norm = np.abs(u).max(axis=-1, keepdims=True)
    u = u / np.maximum(norm, 1.0)
    su = sign * u
    out = np.empty(u.shape[:-1] + (5,), dtype=np.float64)
    np.maximum(su[..., 0], 0.0, out=out[..., 1])
    np.maximum(-su[..., 0], 0.0, out=out[..., 2])
    np.maximum(su[..., 1], 0.0, out=out[..., 3])
    np.maximum(-su[..., 1], 0.0, out=out[..., 4])
    if action_set == "simplex":
        out[..., 0] = np.maximum(1.0 - out[..., 1:].sum(axis=-1), 0.0)
    else:
        out[..., 0] = 0.0
    return out


def assign_landmarks(cost: np.ndarray) -> np.ndarray:
    """Minimum-total-cost assignment of agents to distinct landmarks, per world.

    cost: ``[W, N, L]`` (``N <= L``), cost of agent a going to landmark l. Returns int64 ``[W, N]``, the
    landmark of each agent. For ``L <= 7`` every injective map is enumerated at once with numpy (ties go
    to the lexicographically first); beyond, :func:`scipy.optimize.linear_sum_assignment` per world
    (an episode-start cost only).
    """
    cost = np.asarray(cost, dtype=np.float64)
    W, N, L = cost.shape
    if N > L:
        raise ValueError(f"need at least as many landmarks as agents, got N={N}, L={L}")
    if L <= 7:
        perms = np.asarray(list(itertools.permutations(range(L), N)), dtype=np.int64)  # [P, N]
        total = cost[:, np.arange(N)[None, :], perms].sum(axis=-1)  # [W, P]
        return perms[np.argmin(total, axis=1)]
    from scipy.optimize import linear_sum_assignment

    out = np.empty((W, N), dtype=np.int64)
    for w in range(W):
        rows, cols = linear_sum_assignment(cost[w])
        out[w, rows] = cols
    return out


# -- policies ----------------------------------------------------------------------------------------
class Policy:
    """Base class: ``reset(env)`` at each episode start, ``act(env, obs=None)`` each step."""

    name = "policy"

    def reset(self, env: VecEnv) -> None:  # noqa: B027 - deliberately empty: stateless policies
        """Start an episode (after ``env.reset``); stateless policies do nothing."""

    def act(self, env: VecEnv, obs: np.ndarray | None = None) -> np.ndarray:
        """Actions ``float32 [W, N, act_dim]`` for the current state of every world."""
        raise NotImplementedError

    def describe(self, convention: str | None = None) -> dict[str, Any]:
        """Plain-data description (written next to measured numbers); ``convention`` resolves
        convention-dependent settings (the PD gains)."""
        return {"policy": self.name}


class RandomPolicy(Policy):
    """Every action entry (move and say) drawn i.i.d. ``U(0, 1)`` each step, like an untrained stochastic
    policy. Under ``mpe`` the force per axis is then ``5 * (a1 - a2)``, triangular on ``[-5, 5]``.
    The draws come from the policy's own generator (``seed``), never from the env's streams."""

    name = "random"

    def __init__(self, seed: int = 0) -> None:
        self.seed = int(seed)
        self.rng = np.random.default_rng(self.seed)

    def act(self, env: VecEnv, obs: np.ndarray | None = None) -> np.ndarray:
        return self.rng.random((env.num_worlds, env.n_agents, env.act_dim), dtype=np.float32)

    def describe(self, convention: str | None = None) -> dict[str, Any]:
        return {"policy": self.name, "policy_seed": self.seed, "rule": "each entry U(0,1) i.i.d. per step"}


class NoopPolicy(Policy):
    """All-zero action vectors: zero force under both conventions, and a silent (zero) say vector.
    Agents start at rest (MPE reset), so they never move: the return is that of the initial layout."""

    name = "noop"

    def act(self, env: VecEnv, obs: np.ndarray | None = None) -> np.ndarray:
        return np.zeros((env.num_worlds, env.n_agents, env.act_dim), dtype=np.float32)

    def describe(self, convention: str | None = None) -> dict[str, Any]:
        return {"policy": self.name, "rule": "all-zero action vectors"}


class _PD(Policy):
    """PD-controlled policies. ``kp``/``kd`` left ``None`` take the tuned gains of the env's convention."""

    tuned: dict[str, tuple[float, float]] = {}

    def __init__(self, kp: float | None, kd: float | None, action_set: str = "simplex") -> None:
        if action_set not in ACTION_SETS:
            raise ValueError(f"action_set must be one of {ACTION_SETS}, got {action_set!r}")
        self.kp = None if kp is None else float(kp)
        self.kd = None if kd is None else float(kd)
        self.action_set = action_set

    def gains(self, convention: str = "mpe") -> tuple[float, float]:
        """``(kp, kd)`` used under ``convention``: the given ones, else the tuned ones."""
        kp, kd = self.tuned[convention]
        return (kp if self.kp is None else self.kp, kd if self.kd is None else self.kd)

    def _actions(self, env: VecEnv, u: np.ndarray, say: np.ndarray | None = None) -> np.ndarray:
        maps = env.world.act_map  # a phase's hidden action map (privileged): ask for M^-1 u = M^T u
        if maps is not None:
            u = np.einsum("nba,wnb->wna", maps, u)
        move = force_to_action(u, action_sign(env), self.action_set)
        out = np.zeros((env.num_worlds, env.n_agents, env.act_dim), dtype=np.float32)
        out[..., :5] = move
        if say is not None:
            out[..., 5:] = say
        return out

    def describe(self, convention: str | None = None) -> dict[str, Any]:
        if convention is None:
            kp, kd = self.kp, self.kd
        else:
            kp, kd = self.gains(convention)
        return {"policy": self.name, "kp": kp, "kd": kd, "action_set": self.action_set}


class ScriptedNavigation(_PD):
    """Navigation: fixed assignment plus a PD controller (privileged: reads world positions).

    ``reset``: agents are assigned to distinct landmarks by minimum total Euclidean distance
    (:func:`assign_landmarks`) from the initial positions (``assignment_cost="squared"``: minimum total
    squared distance instead); the assignment holds for the episode.
    ``act``: each agent's force is ``kp * (landmark - pos) - kd * vel`` (action units), saturated and
    written by :func:`force_to_action`. Obstacle-blind (the obstacles are hidden from the agents too);
    it does not steer around other agents either.
    """

    name = "scripted"
    tuned = NAV_GAINS

    def __init__(
        self,
        kp: float | None = None,
        kd: float | None = None,
        action_set: str = "simplex",
        assignment_cost: str = "distance",
    ) -> None:
        super().__init__(kp, kd, action_set)
        if assignment_cost not in ("distance", "squared"):
            raise ValueError(f"assignment_cost must be 'distance' or 'squared', got {assignment_cost!r}")
        self.assignment_cost = assignment_cost
        self.assignment: np.ndarray | None = None

    def describe(self, convention: str | None = None) -> dict[str, Any]:
        return {**super().describe(convention), "assignment_cost": self.assignment_cost}

    def reset(self, env: VecEnv) -> None:
        w = env.world
        N, L = w.N, w.L
        geo = w.dist if self.assignment_cost == "distance" else w.d2
        cost = geo[N : N + L].transpose(2, 1, 0)  # dist[N + l, a, w] -> [W, N(agent), L]
        self.assignment = assign_landmarks(cost)
        self._rows = (N + self.assignment).T  # [N, W]: entity index of each agent's landmark

    def act(self, env: VecEnv, obs: np.ndarray | None = None) -> np.ndarray:
        if self.assignment is None or self.assignment.shape != (env.num_worlds, env.n_agents):
            raise RuntimeError("ScriptedNavigation: call reset(env) at the start of each episode")
        w = env.world
        N = w.N
        cols = np.arange(w.W)[None, :]
        # rel[:, e, i, w] = pos_e - pos_i: the offset from agent i to its landmark, [2, N, W].
        delta = w.rel[:, self._rows, np.arange(N)[:, None], cols]
        u = pd_force(delta.transpose(2, 1, 0), w.vel, *self.gains(env.convention))  # [W, N, 2]
        return self._actions(env, u)


def _comm_slices(env: VecEnv) -> tuple[slice, slice, slice, slice]:
    """Observation slices of the communication scenario: vel, landmark offsets, goal colour, heard comm."""
    L, c = env.world.L, env.world.dim_c
    r = 2 + 2 * L
    return slice(0, 2), slice(2, r), slice(r, r + 3), slice(r + 3, r + 3 + c)


def _decode_colour(colour: np.ndarray) -> np.ndarray:
    """Landmark index of observed colours ``[..., 3]`` (nearest of :data:`LANDMARK_COLORS`)."""
    d = ((colour[..., None, :] - LANDMARK_COLORS) ** 2).sum(axis=-1)
    return np.argmin(d, axis=-1)


def _check_comm(env: VecEnv, who: str) -> None:
    if env.scenario.name != "communication":
        raise ValueError(f"{who} needs the communication scenario, got {env.scenario.name!r}")


class ScriptedCommunication(_PD):
    """Communication from observations only (what a learned policy sees).

    Speak: agent i reads the colour in its own observation (the colour of ``goal[i]``, the landmark its
    partner must reach), decodes it to the landmark index (landmarks appear in the observation in that
    index order, coloured :data:`LANDMARK_COLORS`) and says it one-hot: ``say[goal[i]] = 1``.
    Listen: agent j reads its partner's last say vector from its observation, takes the landmark
    ``argmax(heard[:L])`` and drives there with the PD controller on the observed offset and own
    velocity. While nothing has been heard (the first step of an episode: comm starts at zero) it heads
    for the centroid of the landmarks (``while_silent="centroid"``, the point that minimises the expected
    squared distance to a goal it does not know yet) or only brakes (``"stay"``: ``-kd * vel``, zero at rest).
    """

    name = "scripted"
    tuned = COMM_GAINS

    def __init__(
        self,
        kp: float | None = None,
        kd: float | None = None,
        action_set: str = "simplex",
        while_silent: str = "centroid",
    ) -> None:
        super().__init__(kp, kd, action_set)
        if while_silent not in ("centroid", "stay"):
            raise ValueError(f"while_silent must be 'centroid' or 'stay', got {while_silent!r}")
        self.while_silent = while_silent

    def describe(self, convention: str | None = None) -> dict[str, Any]:
        return {**super().describe(convention), "while_silent": self.while_silent}

    def act(self, env: VecEnv, obs: np.ndarray | None = None) -> np.ndarray:
        _check_comm(env, "ScriptedCommunication")
        if obs is None:
            obs = env.observe()
        obs = np.asarray(obs, dtype=np.float64)
        W, N = obs.shape[:2]
        L = env.world.L
        s_vel, s_rel, s_col, s_heard = _comm_slices(env)
        ph = env.phase  # the hidden changes of a phase, known to this privileged reference
        goal = _decode_colour(obs[..., s_col])  # the colour's landmark ...
        if ph.goal_permutation is not None:  # ... under the phase's colour -> landmark map
            goal = np.asarray(ph.goal_permutation)[goal]
        if ph.message_permutation is not None:  # say the symbol the partner hears as the goal
            goal = np.argsort(np.asarray(ph.message_permutation))[goal]
        say = np.zeros((W, N, env.world.dim_c))
        np.put_along_axis(say, goal[..., None], 1.0, axis=-1)
        heard = obs[..., s_heard][..., :L]
        target = np.argmax(heard, axis=-1)  # [W, N]
        valid = heard.max(axis=-1) > 0.5
        rel = obs[..., s_rel].reshape(W, N, L, 2) - np.asarray(ph.landmark_obs_offset)  # where they really are
        delta = np.take_along_axis(rel, target[..., None, None], axis=2)[:, :, 0]
        silent = rel.mean(axis=2) if self.while_silent == "centroid" else np.zeros_like(delta)
        delta = np.where(valid[..., None], delta, silent)
        u = pd_force(delta, obs[..., s_vel], *self.gains(env.convention))
        return self._actions(env, u, say)


class OracleCommunication(_PD):
    """The communication ceiling: each agent drives to its own goal landmark from the world state
    (``goal[partner(j)]`` for agent j) from the first step, with the same PD controller; it says its
    partner's goal like :class:`ScriptedCommunication` (the reward ignores what is said)."""

    name = "oracle"

    tuned = COMM_GAINS

    def __init__(self, kp: float | None = None, kd: float | None = None, action_set: str = "simplex") -> None:
        super().__init__(kp, kd, action_set)

    def act(self, env: VecEnv, obs: np.ndarray | None = None) -> np.ndarray:
        _check_comm(env, "OracleCommunication")
        w, sc = env.world, env.scenario
        assert isinstance(sc, Communication)  # _check_comm
        N, W = w.N, w.W
        own_goal = sc.goal[:, sc.partner]  # [W, N]: landmark agent j must reach
        rows = (N + own_goal).T  # [N, W]
        delta = w.rel[:, rows, np.arange(N)[:, None], np.arange(W)[None, :]]  # [2, N, W]
        u = pd_force(delta.transpose(2, 1, 0), w.vel, *self.gains(env.convention))
        say = np.zeros((W, N, w.dim_c))
        np.put_along_axis(say, sc.goal[..., None], 1.0, axis=-1)
        return self._actions(env, u, say)


# -- evaluation ---------------------------------------------------------------------------------------
def mean_ci(x: np.ndarray, level: float = 0.95) -> dict[str, float]:
    """Mean, Student-t confidence interval of the mean (``level``), sample std (ddof 1) and n."""
    x = np.asarray(x, dtype=np.float64).ravel()
    n = x.size
    mean = float(x.mean()) if n else math.nan
    if n < 2:
        return {"mean": mean, "ci_low": math.nan, "ci_high": math.nan, "std": math.nan, "n": int(n)}
    std = float(x.std(ddof=1))
    from scipy.stats import t

    half = float(t.ppf(0.5 + level / 2, n - 1)) * std / math.sqrt(n)
    return {"mean": mean, "ci_low": mean - half, "ci_high": mean + half, "std": std, "n": int(n)}


def rollout(policy: Policy, env: VecEnv, episode: int = 0) -> np.ndarray:
    """One episode in every world of ``env`` (``env.reset(episode)``, then ``episode_length`` steps);
    returns the team return per world, float64 ``[W]``: the sum over steps of the mean over agents of
    the reward (the training loop's team return; under ``mpe`` every agent gets the team reward)."""
    obs = env.reset(episode)
    policy.reset(env)
    ret = np.zeros(env.num_worlds)
    done = False
    while not done:
        obs, rew, done = env.step(policy.act(env, obs))
        ret += rew.mean(axis=1, dtype=np.float64)
    return ret


def evaluate(
    policy: Policy,
    scenario: str,
    episodes: int,
    seed: int,
    phase: int | None = None,
    convention: str = "mpe",
    *,
    batch_size: int = 5000,
    **env_kwargs: Any,
) -> dict[str, Any]:
    """Run ``episodes`` episodes of ``policy`` and summarise their team returns.

    One :func:`make_vec_env` (``scenario``, ``seed``, ``convention``, ``env_kwargs`` such as ``n_agents``
    or ``schedule``) with ``W = min(episodes, batch_size)`` worlds; each batch is one reset of every
    world, so episode ``k * W + w`` is world w's k-th episode (all in one batch when ``episodes <=
    batch_size``). ``phase``: schedule phase index to evaluate in (the batch resets with the phase's
    first episode index, ``schedule.first_episode(phase)``; for the ``-ns`` scenarios 0 = no obstacles,
    1 = the two hidden obstacles, 2 = none again); ``None`` means phase 0.

    Returns ``returns`` (float64 ``[episodes]``), ``mean``, ``ci_low``/``ci_high`` (95 % Student-t
    interval of the mean), ``std`` (ddof 1), ``n``, and the settings (``scenario``, ``phase``,
    ``episode_index``, ``seed``, ``convention``, ``n_obstacles``, the policy's description).
    """
    if isinstance(episodes, bool) or not isinstance(episodes, (int, np.integer)) or episodes < 1:
        raise ValueError(f"episodes must be an int >= 1, got {episodes!r}")
    W = int(min(episodes, batch_size))
    env = make_vec_env(scenario, W, seed, convention=convention, **env_kwargs)
    k = 0 if phase is None else int(phase)
    ep_index = env.schedule.first_episode(k)
    chunks, done = [], 0
    while done < episodes:
        chunks.append(rollout(policy, env, ep_index))
        done += W
    returns = np.concatenate(chunks)[:episodes]
    out: dict[str, Any] = {**policy.describe(convention), "scenario": scenario, "phase": k, "episode_index": ep_index}
    out.update(seed=int(seed), convention=convention, n_obstacles=int(env.phase.n_obstacles), episodes=int(episodes))
    out.update(mean_ci(returns))
    out["ci"] = "95% Student-t interval of the mean"
    out["returns"] = returns
    return out


def evaluate_phases(
    policy: Policy, scenario: str, episodes: int, seed: int, **kwargs: Any
) -> dict[int, dict[str, Any]]:
    """:func:`evaluate` in every phase of the scenario's schedule (one phase for the standard scenarios)."""
    n = len(make_vec_env(scenario, 1, seed, **{k: v for k, v in kwargs.items() if k != "batch_size"}).schedule.phases)
    return {k: evaluate(policy, scenario, episodes, seed, phase=k, **kwargs) for k in range(n)}


def normalised_score(score: float | np.ndarray, random: float, scripted: float) -> float | np.ndarray:
    """``(score - random) / (scripted - random)``: 0 at the random policy, 1 at the scripted reference."""
    return (np.asarray(score, dtype=np.float64) - random) / (scripted - random)


# -- tuning and the measured table ---------------------------------------------------------------------
TUNING_SEED = 1
"""Env seed of the tuning seed set (worlds 0..episodes-1 of ``make_vec_env(..., seed=1)``)."""
EVALUATION_SEED = 2
"""Env seed of the evaluation seed set (disjoint streams from the tuning set); also the random policy's seed."""
TUNING_EPISODES = 2000
EVALUATION_EPISODES = 5000
KP_GRID = (0.5, 1.0, 2.0, 4.0, 8.0, 12.0, 16.0, 18.0, 20.0, 24.0, 32.0, 48.0)
KD_GRID = (0.0, 0.25, 0.5, 0.75, 1.0, 1.25, 1.5, 1.75, 2.0, 2.5, 3.0, 4.0)


def _scripted_for(scenario: str) -> type[_PD]:
    return ScriptedNavigation if scenario.removesuffix("-ns") == "navigation" else ScriptedCommunication


def tune_gains(
    scenario: str,
    kp_grid: tuple[float, ...] = KP_GRID,
    kd_grid: tuple[float, ...] = KD_GRID,
    episodes: int = TUNING_EPISODES,
    seed: int = TUNING_SEED,
    action_set: str = "simplex",
    **env_kwargs: Any,
) -> dict[str, Any]:
    """Grid search of the scripted policy's ``(kp, kd)`` on the tuning seed set (standard scenario,
    phase 0): the pair with the highest mean team return over ``episodes`` episodes (every pair sees the
    same episodes). Returns ``best`` ``(kp, kd)``, ``best_mean`` and ``table`` ``{(kp, kd): mean}``."""
    cls = _scripted_for(scenario)
    table: dict[tuple[float, float], float] = {}
    for kp in kp_grid:
        for kd in kd_grid:
            table[(float(kp), float(kd))] = evaluate(cls(kp, kd, action_set), scenario, episodes, seed, **env_kwargs)[
                "mean"
            ]
    best = max(table, key=lambda k: table[k])
    return {
        "scenario": scenario,
        "seed": seed,
        "episodes": episodes,
        "best": best,
        "best_mean": table[best],
        "table": table,
    }


def _policies(base: str, seed: int) -> list[tuple[str, Policy]]:
    """``(variant, policy)`` pairs measured per scenario; variant ``default`` is what reports use."""
    if base == "navigation":
        return [
            ("default", ScriptedNavigation()),
            ("default", RandomPolicy(seed)),
            ("default", NoopPolicy()),
            ("box", ScriptedNavigation(action_set="box")),
            ("squared-assignment", ScriptedNavigation(assignment_cost="squared")),
        ]
    return [
        ("default", ScriptedCommunication()),
        ("default", OracleCommunication()),
        ("default", RandomPolicy(seed)),
        ("default", NoopPolicy()),
        ("box", ScriptedCommunication(action_set="box")),
        ("box", OracleCommunication(action_set="box")),
        ("silent-stay", ScriptedCommunication(while_silent="stay")),
    ]


MEASURED = (
    ("navigation", 0),
    ("navigation-ns", 0),
    ("navigation-ns", 1),
    ("communication", 0),
    ("communication-ns", 0),
    ("communication-ns", 1),
)
"""(scenario, phase) pairs of the measured table; phase 2 of the ``-ns`` scenarios is configured as phase 0."""


def measure(
    episodes: int = EVALUATION_EPISODES,
    seed: int = EVALUATION_SEED,
    conventions: tuple[str, ...] = ("mpe", "pettingzoo"),
    cases: tuple[tuple[str, int], ...] = MEASURED,
) -> list[dict[str, Any]]:
    """Every reference policy on every (scenario, phase) of ``cases`` under each convention: one row per
    evaluation (the :func:`evaluate` summary without the per-episode returns, plus ``variant``)."""
    rows = []
    for convention in conventions:
        for scenario, phase in cases:
            for variant, policy in _policies(scenario.removesuffix("-ns"), seed):
                r = evaluate(policy, scenario, episodes, seed, phase=phase, convention=convention)
                r.pop("returns")
                rows.append({"variant": variant, **r})
    return rows


SUITE_REFERENCES_FILE = "results/references/suite.json"
"""The reference returns of every change kind's changed world (:func:`measure_suite`)."""


def measure_suite(episodes: int = EVALUATION_EPISODES, seed: int = EVALUATION_SEED) -> list[dict[str, Any]]:
    """The scripted (told the hidden change), random and no-op policies in the changed world of every change
    kind of :data:`macph.envs.suite.CHANGE_KINDS`, ``mpe`` convention: one row per (kind, policy), with the
    kind's phase (its fields) so that reports can find it by content (:func:`reference_levels`)."""
    from .schedule import Phase, Schedule
    from .suite import CHANGE_KINDS

    rows = []
    for (scenario, name), kind in CHANGE_KINDS.items():
        phase = kind.as_phase()
        for variant, policy in _policies(scenario, seed):
            if variant != "default":
                continue
            r = evaluate(policy, scenario, episodes, seed, schedule=Schedule.stationary(phase))
            r.pop("returns")
            rows.append({"kind": name, **r, "scenario": scenario, "phase_fields": phase.to_dict(), "variant": variant})
        assert Phase.from_dict(rows[-1]["phase_fields"]) == phase
    return rows


def reference_levels(scenario: str, phase: Any, convention: str = "mpe") -> dict[str, dict[str, Any]]:
    """The measured reference rows ``{policy: row}`` (``scripted``, ``random``, ``noop``, and ``oracle`` where
    measured) of the world a :class:`~macph.envs.schedule.Phase` describes, found by its content: the paper's
    world in ``references.json``; the paper's obstacles (two hidden obstacles at the schedule's positions) as
    its ``-ns`` phase 1; any other world among the change kinds of ``suite.json`` (``mpe`` only). ``{}`` when
    the world was not measured."""
    from .schedule import Phase

    base = scenario.removesuffix("-ns")
    ph = phase if isinstance(phase, Phase) else Phase.from_dict(dict(phase))
    plain = Phase().to_dict()
    changed = {k for k, v in ph.to_dict().items() if plain.get(k) != v}
    try:
        refs = load_references()
    except (OSError, ValueError, KeyError):
        refs = {}
    if not changed:
        return {pol: r for (sc, k, pol, conv), r in refs.items() if sc == base and k == 0 and conv == convention}
    if changed == {"n_obstacles"} and ph.n_obstacles == 2:
        return {
            pol: r for (sc, k, pol, conv), r in refs.items() if sc == f"{base}-ns" and k == 1 and conv == convention
        }
    if convention != "mpe":
        return {}
    import json

    candidates = [Path(__file__).resolve().parents[2] / SUITE_REFERENCES_FILE, Path.cwd() / SUITE_REFERENCES_FILE]
    path = next((c for c in candidates if c.is_file()), None)
    if path is None:
        return {}
    rows = json.loads(path.read_text())["rows"]
    return {r["policy"]: r for r in rows if r["scenario"] == base and Phase.from_dict(r["phase_fields"]) == ph}


REFERENCES_FILE = "results/references/references.json"
"""Where the measured reference returns live, relative to the repository (or the working directory)."""


def references_path() -> Path:
    """``results/references/references.json`` of the checkout this package is in, else of the working
    directory (a copy of the package outside the repository, an installed wheel); the first path when neither
    exists."""
    candidates = [Path(__file__).resolve().parents[2] / REFERENCES_FILE, Path.cwd() / REFERENCES_FILE]
    return next((c for c in candidates if c.is_file()), candidates[0])


def load_references(path: str | None = None) -> dict[tuple[str, int, str, str], dict[str, Any]]:
    """The ``default``-variant rows of ``results/references/references.json`` (:func:`references_path`)
    keyed by ``(scenario, phase, policy, convention)``."""
    import json

    p = Path(path) if path is not None else references_path()
    rows = json.loads(p.read_text())["rows"]
    return {(r["scenario"], r["phase"], r["policy"], r["convention"]): r for r in rows if r["variant"] == "default"}


def _main(argv: list[str] | None = None) -> int:
    import argparse
    import json

    ap = argparse.ArgumentParser(prog="python -m macph.envs.reference", description=__doc__.splitlines()[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    t = sub.add_parser("tune", help="grid-search the PD gains on the tuning seed set")
    t.add_argument("--scenario", default="navigation")
    t.add_argument("--action-set", default="simplex", choices=ACTION_SETS)
    t.add_argument("--convention", default="mpe", choices=("mpe", "pettingzoo"))
    t.add_argument("--top", type=int, default=8)
    m = sub.add_parser("measure", help="measure every reference policy on the evaluation seed set")
    m.add_argument("--out", default=None, help="write the JSON here (default: print)")
    m.add_argument("--episodes", type=int, default=EVALUATION_EPISODES)
    ms = sub.add_parser("measure-suite", help="the same in the changed world of every change kind (suite.json)")
    ms.add_argument("--out", default=None, help="write the JSON here (default: print)")
    ms.add_argument("--episodes", type=int, default=EVALUATION_EPISODES)
    a = ap.parse_args(argv)
    if a.cmd == "measure-suite":
        doc = {
            "about": "team return per episode of the reference policies in the changed world of every change kind "
            "(macph.envs.suite.CHANGE_KINDS), mpe convention; the scripted policy is told the hidden change; "
            "ci = 95% Student-t interval of the mean",
            "command": "python -m macph.envs.reference measure-suite --out results/references/suite.json",
            "evaluation_seed": EVALUATION_SEED,
            "evaluation_episodes": a.episodes,
            "rows": measure_suite(a.episodes),
        }
        text = json.dumps(doc, indent=1)
        if a.out:
            Path(a.out).write_text(text + "\n")
        else:
            print(text)
        return 0
    if a.cmd == "tune":
        res = tune_gains(a.scenario, action_set=a.action_set, convention=a.convention)
        print(
            f"{a.scenario} ({a.action_set}, {a.convention}), tuning seed {res['seed']}, {res['episodes']} episodes per pair"
        )
        for (kp, kd), v in sorted(res["table"].items(), key=lambda kv: -kv[1])[: a.top]:
            print(f"  kp={kp:g} kd={kd:g}: {v:.3f}")
        print(f"best: kp={res['best'][0]:g} kd={res['best'][1]:g} ({res['best_mean']:.3f})")
        return 0
    rows = measure(episodes=a.episodes)
    doc = {
        "about": "team return per episode (sum over 25 steps of the mean over agents of the reward) of the "
        "reference policies of macph.envs.reference; ci = 95% Student-t interval of the mean; "
        "variant 'default' is what reports use",
        "command": "python -m macph.envs.reference measure --out results/references/references.json",
        "evaluation_seed": EVALUATION_SEED,
        "tuning_seed": TUNING_SEED,
        "gains": {"navigation": NAV_GAINS, "communication": COMM_GAINS},
        "tuning": {
            "command": "python -m macph.envs.reference tune --scenario {navigation,communication} --convention {mpe,pettingzoo}",
            "scenarios": "navigation, communication (standard, phase 0), the default policy (simplex actions)",
            "episodes": TUNING_EPISODES,
            "kp_grid": KP_GRID,
            "kd_grid": KD_GRID,
            "criterion": "highest mean team return on the tuning seed set",
        },
        "evaluation_episodes": a.episodes,
        "rows": rows,
    }
    head = json.dumps({k: v for k, v in doc.items() if k != "rows"}, indent=1)
    body = ",\n".join("  " + json.dumps(r) for r in rows)
    text = head[:-2] + ',\n "rows": [\n' + body + "\n ]\n}"  # one row per line
    if a.out:
        Path(a.out).parent.mkdir(parents=True, exist_ok=True)
        Path(a.out).write_text(text + "\n")
    else:
        print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(_main())
