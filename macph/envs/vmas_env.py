"""VMAS scenarios as a scenario: :class:`VmasVecEnv`, all W worlds in one batched VMAS simulation.

``--env vmas:<scenario>`` (e.g. ``vmas:balance``, ``vmas:navigation``) names a scenario of VMAS (the Vectorized
Multi-Agent Simulator, proroklab; ``pip install vmas``). Where :class:`~macph.envs.external.ExternalVecEnv` steps W
copies of a PettingZoo env in a Python loop, this builds **one** VMAS ``Environment`` with ``num_envs = W`` (every
world of every run, run-major) and steps them all with one ``env.step``: VMAS's own vectorised simulation, on its
torch tensors; the interface (``spec``, ``reset(episode)``, ``step(act)``, ``last_dones``, ``reset_evaluation``) is
the third-party envs' (the module docstring of :mod:`macph.envs.external` holds the rules, which apply here too):

- **Agents** are VMAS's policy agents, in its order, named by ``agent.name``.
- **Spaces**: VMAS's old-gym spaces are converted to gymnasium's (``Box``, ``Discrete``, ``Dict``, ``Tuple``) and
  mapped as a PettingZoo env's: observations flattened (a ``Dict`` observation concatenated in sorted key order)
  and zero-padded to the largest agent's; ``continuous_actions=True`` (VMAS's default) gives every agent a
  ``Box(-u_range, u_range)`` force (plus ``[0, 1]`` comm slots for speaking agents), learnt with the tanh head by
  default; ``continuous_actions=False`` gives ``Discrete(n)`` actions (VMAS's flat index over its per-axis choices),
  the arg-max of a softmax head. ``multidiscrete_actions`` is refused (no MultiDiscrete head).
- **Episodes** last VMAS's ``max_steps`` (``env_kwargs.max_steps``, or ``episode_length``; the two must agree),
  all worlds in lockstep. A world that VMAS reports *terminated* before (its scenario's ``done``) is absorbing until
  the episode ends: its agents get ``done = 1`` from that step, reward 0 and their last observation (the step of
  the time limit itself is a truncation: done 0, it bootstraps).
- **Seeds**: episode k of the batch is reset with ``seed_for(seed, 0, k)``, one seed for all W worlds, which VMAS
  turns into W different initial states. VMAS keeps its random state apart from the caller's (its ``local_seed``),
  so the learner's generators are untouched. A world's episodes depend on W (as the learner's noise stream of a
  run depends on R): runs stay independent, each draws its own worlds.
- ``env_kwargs`` go to ``vmas.make_env``: the scenario's own keyword arguments (``n_agents``, ...) and VMAS's
  ``continuous_actions``, ``max_steps``; the device is the CPU (the trainer reads numpy).

Non-stationary VMAS envs (``env_phases`` / ``env_change``) are not supported yet; render is VMAS's own
(``render(mode="rgb_array")``, which needs pyglet and a display).
"""

from __future__ import annotations

import sys
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np
import torch

from ..configs import ConfigError
from .external import (
    AgentSpace,
    ExternalVecEnv,
    _agent_space,
    check_sizes,
    describe_spaces,
    register_batched,
    seed_for,
    spec_of,
)

__all__ = ["VMAS_PREFIX", "VmasVecEnv", "is_vmas", "to_gymnasium", "vmas_probe", "vmas_scenario"]

VMAS_PREFIX = "vmas:"
"""``env`` values that name a VMAS scenario: ``vmas:<scenario>``."""

_REFUSED = {
    "multidiscrete_actions": "MultiDiscrete actions have no head here; use continuous_actions or the flat Discrete",
    "dict_spaces": "macph reads VMAS's per-agent lists itself",
    "terminated_truncated": "macph asks VMAS for both flags itself",
    "wrapper": "the batched VMAS env is used directly",
    "num_envs": "the worlds are runs x envs_per_run",
    "seed": "seeds come from the config's seed",
    "grad_enabled": "actions are not differentiated through the simulator",
    "device": "the trainer reads the simulation's tensors as numpy arrays on the CPU",
}
"""``vmas.make_env`` arguments that macph sets itself, with why."""


def is_vmas(ref: Any) -> bool:
    """Whether ``env`` names a VMAS scenario (``vmas:<scenario>``)."""
    return isinstance(ref, str) and ref.strip().startswith(VMAS_PREFIX)


def vmas_scenario(ref: str) -> str:
    """The scenario name of ``vmas:<scenario>``."""
    name = ref.strip()[len(VMAS_PREFIX) :].strip()
    if not name or ":" in name:
        raise ConfigError(f"env {ref!r}: a VMAS scenario is named vmas:<scenario>, e.g. vmas:balance")
    return name


def _vmas() -> Any:
    try:
        import vmas
    except ImportError as exc:
        raise ConfigError(
            f"env vmas:...: the vmas package is not installed ({exc}); install it with: pip install vmas"
        ) from None
    return vmas


def to_gymnasium(space: Any) -> Any:
    """A gymnasium space equal to the old-gym (or gymnasium) ``space`` VMAS gives: Box, Discrete, MultiDiscrete,
    Dict and Tuple are rebuilt from their bounds, sizes and members."""
    from gymnasium import spaces

    kind = type(space).__name__
    if kind == "Box":
        return spaces.Box(np.asarray(space.low), np.asarray(space.high), tuple(space.shape), space.dtype)
    if kind == "Discrete":
        return spaces.Discrete(int(space.n), start=int(getattr(space, "start", 0)))
    if kind == "MultiDiscrete":
        return spaces.MultiDiscrete(np.asarray(space.nvec))
    if kind == "Dict":
        return spaces.Dict({k: to_gymnasium(v) for k, v in space.spaces.items()})
    if kind == "Tuple":
        return spaces.Tuple([to_gymnasium(v) for v in space.spaces])
    raise ConfigError(f"VMAS space {space} cannot be converted (Box, Discrete, MultiDiscrete, Dict, Tuple can)")


class _Spaces:
    """The per-agent spaces of a VMAS env, in PettingZoo's form (``observation_space(agent)``), for
    :func:`~macph.envs.external._agent_space`."""

    def __init__(self, names: list[str], obs: Sequence[Any], act: Sequence[Any]) -> None:
        self._obs_t = dict(zip(names, (to_gymnasium(s) for s in obs)))
        self._act = dict(zip(names, (to_gymnasium(s) for s in act)))

    def observation_space(self, agent: str) -> Any:
        return self._obs_t[agent]

    def action_space(self, agent: str) -> Any:
        return self._act[agent]


def _make_kwargs(ref: str, env_kwargs: Mapping[str, Any], episode_length: int | None) -> tuple[dict[str, Any], int]:
    """``vmas.make_env``'s keyword arguments and the episode length (``max_steps`` and ``episode_length`` agree)."""
    kw = dict(env_kwargs)
    for name, why in _REFUSED.items():
        if name in kw:
            raise ConfigError(f"env {ref}: env_kwargs.{name} is not for macph's VMAS envs ({why})")
    kw.pop("render_mode", None)
    steps = kw.pop("max_steps", None)
    if steps is not None and (isinstance(steps, bool) or not isinstance(steps, int) or steps < 1):
        raise ConfigError(f"env {ref}: env_kwargs.max_steps must be an integer >= 1, got {steps!r}")
    if steps is not None and episode_length is not None and int(episode_length) != steps:
        raise ConfigError(
            f"env {ref}: episode_length={episode_length} differs from env_kwargs.max_steps={steps}; VMAS's episodes "
            f"end at max_steps, so give one of them (or both equal)"
        )
    length = steps if steps is not None else episode_length
    if length is None:
        raise ConfigError(
            f"env {ref}: VMAS scenarios have no time limit of their own (max_steps None is an infinite horizon); "
            f"set env_kwargs.max_steps (or episode_length), e.g. --set env_kwargs.max_steps=100"
        )
    return kw, int(length)


def _build(ref: str, num_envs: int, seed: int, kw: Mapping[str, Any], max_steps: int) -> Any:
    vmas = _vmas()
    scenario = vmas_scenario(ref)
    extra = dict(kw)
    continuous = extra.pop("continuous_actions", True)
    clamp = extra.pop("clamp_actions", True)  # rounding of a tanh action at the bound must not fail VMAS's check
    try:
        return vmas.make_env(
            scenario,
            num_envs=int(num_envs),
            device="cpu",
            continuous_actions=bool(continuous),
            max_steps=int(max_steps),
            seed=int(seed),
            dict_spaces=False,
            clamp_actions=bool(clamp),
            terminated_truncated=True,
            **extra,
        )
    except Exception as exc:  # noqa: BLE001 - VMAS and its scenarios may raise anything
        args = ", ".join(f"{k}={v!r}" for k, v in kw.items())
        raise ConfigError(f"env {ref}({args}) raised {type(exc).__name__}: {exc}") from None


def vmas_probe(ref: str, env_kwargs: Mapping[str, Any]) -> tuple[int | None, list[str]]:
    """VMAS's episode limit (``env_kwargs.max_steps``, None when absent) and the scenario's agent names."""
    kw = dict(env_kwargs)
    steps = kw.get("max_steps")
    env = _build(ref, 1, 0, {k: v for k, v in kw.items() if k != "max_steps"}, int(steps) if steps else 1)
    return (int(steps) if steps else None), [a.name for a in env.agents]


class VmasVecEnv(ExternalVecEnv):
    """All W worlds of a VMAS scenario in one batched VMAS ``Environment`` (see the module docstring).

    env: ``vmas:<scenario>``; the other arguments as :class:`~macph.envs.external.ExternalVecEnv`'s (phases are
    refused). Subclasses it for the trainer's view of a third-party env (rebuilt from the config, never pickled)."""

    def __init__(
        self,
        env: str,
        num_worlds: int,
        seed: int,
        episode_length: int | None = None,
        env_kwargs: Mapping[str, Any] | None = None,
        reward: str = "own",
        render_mode: str | None = None,
        render_world: int = 0,
        log: Callable[[str], None] | None = None,
        phases: Sequence[Mapping[str, Any]] | None = None,
        change_points: Sequence[int] = (),
        env_change: str | Callable[[Any, int], Any] | None = None,
    ) -> None:
        check_sizes(num_worlds, reward)
        if phases is not None or env_change is not None or len(tuple(change_points or ())):
            raise ConfigError(f"env {env}: non-stationary VMAS envs (env_phases, env_change) are not supported yet")
        self.ref = self.name = str(env).strip()
        self.env_kwargs = dict(env_kwargs or {})
        self.change_points = np.zeros(0, dtype=np.int64)
        self.phases, self.env_change_ref, self.env_change, self.phase_index = None, None, None, 0
        self.num_worlds, self.seed, self.reward = int(num_worlds), int(seed), reward
        self.log = log or (lambda msg: print(msg, file=sys.stderr))
        self.render_world = int(render_world) if render_mode is not None else -1
        self.render_mode = render_mode
        kw, length = _make_kwargs(self.ref, self.env_kwargs, episode_length)
        self.env_limit = length
        self.vmas = _build(self.ref, self.num_worlds, self.seed, kw, length)
        self.envs: list[Any] = []  # no copies: one batched simulation
        self.agents = [a.name for a in self.vmas.agents]
        if not self.agents:
            raise ConfigError(f"env {self.ref} has no agents")
        shim = _Spaces(self.agents, self.vmas.observation_space.spaces, self.vmas.action_space.spaces)
        self.spaces: list[AgentSpace] = [_agent_space(shim, a) for a in self.agents]
        self.spec = spec_of(self.spaces, length)
        N, od, ad = len(self.agents), self.spec.obs_dim, self.spec.act_dim
        self.n_agents, self.obs_dim, self.act_dim = N, od, ad
        self.episode_length = length
        self.episode = 0
        self.t = length
        self._act_shape = (self.num_worlds, N, ad)
        self._obs_t = torch.zeros((self.num_worlds, N, od), dtype=torch.float32)
        self._rew = torch.zeros((self.num_worlds, N), dtype=torch.float32)
        self._done_world = torch.zeros(self.num_worlds, dtype=torch.bool)
        self.last_dones = np.zeros((self.num_worlds, N), dtype=np.float32)
        """float32 ``[W, N]``: 1 for every agent of a world VMAS terminated at or before the last step."""
        self._warned_truncation = False
        self._low = [torch.as_tensor(s.low, dtype=torch.float32) if s.act_kind == "box" else None for s in self.spaces]
        self._high = [
            torch.as_tensor(s.high, dtype=torch.float32) if s.act_kind == "box" else None for s in self.spaces
        ]

    # -- interface -------------------------------------------------------------------------------
    def describe(self) -> dict[str, Any]:
        """Plain-data record of the env and its agents (meta.json)."""
        return {
            "env": self.ref,
            "env_kwargs": dict(self.env_kwargs),
            "reward": self.reward,
            "agents": describe_spaces(self.spaces),
            "env_episode_limit": self.env_limit,
            "simulator": "vmas (one batched simulation of all worlds)",
        }

    def _write_obs(self, w: int, i: int, value: Any) -> None:  # pragma: no cover - the batched path below
        raise NotImplementedError

    def _gather_obs(self, obs: Sequence[Any]) -> None:
        """VMAS's per-agent observations (``[W, d_i]`` tensors, or dicts of them) into the padded ``[W, N, od]``;
        a terminated world keeps its last observation."""
        live = None if not bool(self._done_world.any()) else ~self._done_world
        for i, (o, sp) in enumerate(zip(obs, self.spaces)):
            flat = (
                torch.cat([o[k].reshape(self.num_worlds, -1) for k in sorted(o)], dim=1)
                if isinstance(o, Mapping)
                else o.reshape(self.num_worlds, -1)
            )
            if flat.shape[1] != sp.obs_size:
                raise ValueError(
                    f"env {self.ref}: agent {sp.name!r} observed {flat.shape[1]} values, its space says {sp.obs_size}"
                )
            if live is None:
                self._obs_t[:, i, : sp.obs_size] = flat
            else:
                self._obs_t[live, i, : sp.obs_size] = flat[live].to(torch.float32)

    def _reset_copies(self, episode: int) -> np.ndarray:
        self.episode = int(episode)
        self.t = 0
        self._obs_t.zero_()
        self._done_world.zero_()
        self.last_dones[...] = 0.0
        obs = self.vmas.reset(seed=seed_for(self.seed, 0, self.episode))
        self._gather_obs(obs)
        return self._obs_t.numpy().copy()

    def reset(self, episode: int = 0) -> np.ndarray:
        """Start episode ``episode`` in every world (one seeded VMAS reset); obs float32 ``[W, N, obs_dim]``."""
        return self._reset_copies(episode)

    def reset_evaluation(self, k: int, phase_episode: int | None = None) -> np.ndarray:
        """Start the k-th greedy evaluation episode, seeded as episode ``k``."""
        return self._reset_copies(k)

    def _vmas_actions(self, act: np.ndarray) -> list[torch.Tensor]:
        a = torch.from_numpy(np.ascontiguousarray(act, dtype=np.float32))
        out = []
        for i, sp in enumerate(self.spaces):
            own = a[:, i, : sp.act_size]
            if sp.act_kind == "discrete":
                out.append(own.argmax(dim=1) + sp.act_start)
            else:
                out.append(torch.maximum(torch.minimum(own, self._high[i]), self._low[i]))  # type: ignore[arg-type]
        return out

    def step(self, act: np.ndarray) -> tuple[np.ndarray, np.ndarray, bool]:
        """Advance every world with one VMAS step; ``act`` float ``[W, N, act_dim]`` (Box slots in the env's
        units, Discrete agents' soft vectors). Returns obs ``[W, N, obs_dim]``, reward ``[W, N]`` float32 and ``done``
        (True after ``episode_length`` steps); per-agent terminal flags in :attr:`last_dones`."""
        if self.t >= self.episode_length:
            raise RuntimeError("episode is over: call reset(episode) before step")
        act = np.asarray(act)
        if act.shape != self._act_shape:
            raise ValueError(f"act must have shape {self._act_shape}, got {act.shape}")
        was_done = self._done_world.clone()
        obs, rews, terminated, _truncated, _ = self.vmas.step(self._vmas_actions(act))
        self._gather_obs(obs)
        rew = self._rew
        torch.stack([r.reshape(self.num_worlds) for r in rews], dim=1, out=rew)
        if bool(was_done.any()):
            rew[was_done] = 0.0  # absorbing: the world's episode ended before this step
        self._done_world |= terminated.reshape(self.num_worlds).to(torch.bool)
        self.last_dones[...] = self._done_world.numpy()[:, None]
        self.t += 1
        out = rew.numpy()
        if self.reward == "team":
            out = np.repeat(out.mean(axis=1, keepdims=True), self.n_agents, axis=1)
        return self._obs_t.numpy().copy(), out.astype(np.float32, copy=True), self.t >= self.episode_length

    def render(self) -> np.ndarray:
        """RGB frame (uint8 ``[H, W, 3]``) of world ``render_world``, drawn by VMAS (pyglet)."""
        if self.render_world < 0:
            raise ConfigError(f"env {self.ref} was built without render_mode")
        try:
            frame = self.vmas.render(mode="rgb_array", env_index=self.render_world, visualize_when_rgb=False)
        except Exception as exc:  # noqa: BLE001 - pyglet may lack a display
            raise ConfigError(f"env {self.ref} could not render: {type(exc).__name__}: {exc}") from None
        return np.ascontiguousarray(np.asarray(frame)[..., :3]).astype(np.uint8, copy=False)

    def close(self) -> None:
        """Nothing to close (VMAS holds tensors only)."""


register_batched(VMAS_PREFIX, vmas_probe, VmasVecEnv)
