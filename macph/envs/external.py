"""Any PettingZoo ``ParallelEnv`` as a scenario: :class:`ExternalVecEnv`, W copies behind the ``VecEnv`` interface.

The trainer sees what it sees of a built-in scenario (``spec``, ``reset(episode)``, ``step(act)``,
``last_dones``); this module maps a third-party env's spaces and episodes onto that interface:

- **Agents** are ``env.possible_agents``, in that order; ``N = len(possible_agents)``.
- **Observations** of every agent are flattened to float32 (a ``Box`` is reshaped, other gymnasium
  spaces go through ``gymnasium.spaces.flatten``) and zero-padded at the end to the largest size, which
  is ``spec.obs_dim``.
- **Actions**: every agent has one action head (``spec.act_heads == (max size,)``); ``spec.act_spaces`` says
  per agent ``discrete`` or ``box`` and ``spec.act_low`` / ``act_high`` hold the boxes' bounds. ``Discrete(n)``:
  the env receives ``start + argmax`` over the agent's own first n entries of the acted soft vector (under
  Gumbel exploration that vector is a Gumbel-softmax sample, so its arg-max is a sample of the policy);
  ``Box(low, high, (d,))``: the env receives the first d entries as they are, in the env's units (clipped to
  the box against rounding): the learner's tanh head (``learner.action=auto``) reaches every point of the box,
  its softmax head (``learner.action=softmax``) only ``low + (high - low) * p`` for p on the simplex. Slots
  past an agent's own size are padding: ``spec.act_mask`` marks them, and the learner makes them exactly 0.
  Other action spaces are refused.
- **Rewards**: ``own`` (each agent its own reward) or ``team`` (every agent the mean over agents).
- **Episodes** run ``episode_length`` steps. An agent that terminates gets ``done = 1`` for that step;
  from then on its slots are absorbing until the next reset: its last observation is held, its reward is
  0, its done flag 1, and the env receives no action for it. An agent truncated by the env before
  ``episode_length`` is absorbing the same way (its truncating step keeps ``done = 0``), with a warning
  once, since the steps after it are then not the env's.
- **Seeds**: copy w is reset with ``seed_for(base_seed, w, episode)`` at every episode, so an episode is
  reproducible from the config alone (the env is rebuilt, never pickled) and action-space sampling is
  never used.
- **Phases** (a non-stationary env): with ``change_points`` and either ``phases`` (one ``env_kwargs``
  override mapping per phase) or ``env_change`` (``f(env, k)``), ``reset(episode)`` puts every copy into
  the phase of ``episode`` at that episode boundary, as ``VecEnv`` does: phase k's copies are rebuilt with
  ``{**env_kwargs, **phases[k]}``, or ``f(env, k)`` is called on each copy (also phase 0's, right after it
  is built). The agents are never told. The phase follows from the episode index alone, so a resumed run
  lands in the right one. Every phase must keep the agents and their spaces (checked for every phase when
  the env is built, and again at each switch).
"""

from __future__ import annotations

import importlib
import json
import os
import sys
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..configs import ConfigError
from ..spec import EnvSpec, episode_length_refusal

__all__ = [
    "EXTERNAL",
    "ExternalVecEnv",
    "AgentSpace",
    "default_episode_length",
    "env_reference",
    "load_env_factory",
    "make_external",
    "register_batched",
    "probe",
    "random_returns",
    "seed_for",
    "spec_of",
]

EXTERNAL = "external"
"""The ``scenario`` recorded for a run on a third-party env (``TrainConfig.env``)."""

EPISODE_LIMIT_ATTRIBUTES = ("max_cycles", "max_steps")
"""Attributes of a PettingZoo env (or its ``unwrapped``) read as its episode length, in this order."""


def seed_for(base_seed: int, world: int, episode: int) -> int:
    """The ``reset`` seed of copy ``world`` at episode ``episode``: a 32-bit draw of
    ``SeedSequence(entropy=base_seed, spawn_key=(world, episode))``."""
    s = np.random.SeedSequence(entropy=int(base_seed), spawn_key=(int(world), int(episode)))
    return int(s.generate_state(1, dtype=np.uint32)[0])


# ---------------------------------------------------------------------------------------------- factories
def _split_reference(ref: str) -> tuple[str, str]:
    if not isinstance(ref, str) or ref.count(":") != 1:
        raise ConfigError(f"env must be 'module:callable' (e.g. mpe2.simple_spread_v4:parallel_env), got {ref!r}")
    module, _, name = ref.partition(":")
    module, name = module.strip(), name.strip()
    if not module or not name:
        raise ConfigError(f"env must be 'module:callable' (e.g. mpe2.simple_spread_v4:parallel_env), got {ref!r}")
    return module, name


def check_reference(ref: str) -> None:
    """Refuse a string that is not of the form ``module:callable`` (nothing is imported)."""
    _split_reference(ref)


def load_env_factory(ref: str) -> Callable[..., Any]:
    """The callable named by ``module:qualname`` (imported), with a clear :class:`ConfigError` otherwise."""
    module_name, qualname = _split_reference(ref)
    try:
        obj: Any = _import_module(module_name)
    except ModuleNotFoundError as exc:
        raise ConfigError(f"env {ref}: cannot import module {module_name!r} ({exc})") from None
    except Exception as exc:  # noqa: BLE001 - a user's module may raise anything on import
        raise ConfigError(f"env {ref}: importing {module_name!r} failed: {type(exc).__name__}: {exc}") from None
    for part in qualname.split("."):
        if not hasattr(obj, part):
            raise ConfigError(f"env {ref}: {module_name!r} has no attribute {qualname!r}")
        obj = getattr(obj, part)
    if not callable(obj):
        raise ConfigError(f"env {ref}: {qualname!r} is a {type(obj).__name__}, not a callable returning a ParallelEnv")
    return obj


def _import_module(name: str) -> Any:
    """``importlib.import_module(name)``, and when that fails, again with the working directory on the path: a
    module beside the user (``my_env.py``) imports for ``--env``, ``env_change`` and every command that rebuilds
    the run (resume, eval, render) without PYTHONPATH (a console script's path lacks the working directory)."""
    try:
        return importlib.import_module(name)
    except ModuleNotFoundError as exc:
        cwd = os.getcwd()
        top = name.partition(".")[0]
        if exc.name != top or cwd in sys.path or "" in sys.path:
            raise
        sys.path.append(cwd)  # after everything installed: never shadows a package
        return importlib.import_module(name)


def env_reference(env: str | Callable[..., Any]) -> str:
    """``module:qualname`` of ``env`` (a string is checked and returned as is).

    A callable is accepted only when importing that name gives back the same object, so that the run's
    record can rebuild it (``resume``, ``eval``, ``render``); a lambda, a local function or one defined in
    ``__main__`` is refused."""
    if isinstance(env, str):
        check_reference(env)
        return env
    if not callable(env):
        raise ConfigError(f"env must be 'module:callable' or a callable returning a ParallelEnv, got {env!r}")
    module, qualname = getattr(env, "__module__", None), getattr(env, "__qualname__", None)
    hint = "define it at module level in an importable module, or pass 'module:callable'"
    if not module or not qualname or "<" in qualname:
        raise ConfigError(f"env {env!r} has no importable name, so the run's record could not rebuild it; {hint}")
    if module == "__main__":
        raise ConfigError(f"env {qualname} is defined in __main__, which resume, eval and render cannot import; {hint}")
    ref = f"{module}:{qualname}"
    try:
        found = load_env_factory(ref)
    except ConfigError:
        found = None
    if found is not env:
        raise ConfigError(f"env {env!r}: importing {ref} does not give back the same callable; {hint}")
    return ref


def _is_aec_env(env: Any) -> bool:
    return hasattr(env, "agent_iter") or hasattr(env, "last")


def _is_parallel_env(env: Any) -> bool:
    """A PettingZoo ParallelEnv (or a wrapper of one that does not subclass it: duck-typed, not an AEC env)."""
    try:
        from pettingzoo.utils.env import ParallelEnv
    except ImportError:  # pragma: no cover - pettingzoo is a dependency
        ParallelEnv = None  # noqa: N806
    if ParallelEnv is not None and isinstance(env, ParallelEnv):
        return True
    needed = ("possible_agents", "reset", "step", "observation_space", "action_space")
    return not _is_aec_env(env) and all(hasattr(env, a) for a in needed)


def _build(ref: str, factory: Callable[..., Any], kwargs: Mapping[str, Any]) -> Any:
    try:
        env = factory(**kwargs)
    except Exception as exc:  # noqa: BLE001 - the user's constructor may raise anything
        args = ", ".join(f"{k}={v!r}" for k, v in kwargs.items())
        raise ConfigError(f"env {ref}({args}) raised {type(exc).__name__}: {exc}") from None
    if not _is_parallel_env(env):
        what = type(env).__name__
        hint = ""
        if _is_aec_env(env):
            hint = " (an AEC env: pass its parallel_env, or wrap it with pettingzoo.utils.conversions.aec_to_parallel)"
        raise ConfigError(f"env {ref} returned a {what}, not a PettingZoo ParallelEnv{hint}")
    return env


def episode_limit(env: Any) -> int | None:
    """The env's own episode length (``max_cycles`` or ``max_steps`` of the env, its ``unwrapped``, or the
    ``unwrapped.env`` where SISL's envs keep it: multiwalker's ``max_cycles`` = 500), if any."""
    inner = getattr(env, "unwrapped", None)
    for obj in (env, inner, getattr(inner, "env", None)):
        for name in EPISODE_LIMIT_ATTRIBUTES:
            value = getattr(obj, name, None) if obj is not None else None
            if isinstance(value, (int, np.integer)) and not isinstance(value, bool) and value > 0:
                return int(value)
    return None


_BATCHED: dict[str, tuple[Callable[..., Any], Callable[..., Any]]] = {}
"""Third-party simulators that batch their own worlds, by the prefix of their reference (``vmas:``): their probe
(``probe(ref, env_kwargs) -> (episode limit, agents)``) and their vectorised env class. They register themselves
(:func:`register_batched`; :mod:`macph.envs.vmas_env` on import, which ``macph.envs`` does), so this module imports
none of them."""


def register_batched(prefix: str, probe: Callable[..., Any], factory: Callable[..., Any]) -> None:
    """Route references starting with ``prefix`` to ``probe`` and ``factory`` (an ExternalVecEnv subclass)."""
    _BATCHED[prefix] = (probe, factory)


def _batched(ref: Any) -> tuple[Callable[..., Any], Callable[..., Any]] | None:
    if not isinstance(ref, str):
        return None
    name = ref.strip()
    return next((v for prefix, v in _BATCHED.items() if name.startswith(prefix)), None)


def probe(ref: str, env_kwargs: Mapping[str, Any] | None = None) -> tuple[int | None, list[str]]:
    """Build ``ref`` once: its own episode limit (:func:`episode_limit`, or VMAS's ``max_steps``) and its agents."""
    batched = _batched(ref)
    if batched is not None:
        return batched[0](ref, dict(env_kwargs or {}))
    env = _build(ref, load_env_factory(ref), dict(env_kwargs or {}))
    try:
        return episode_limit(env), [str(a) for a in env.possible_agents]
    finally:
        _close(env)


def default_episode_length(ref: str, env_kwargs: Mapping[str, Any] | None = None) -> int:
    """The episode length of a config that names ``env`` but no ``episode_length``: the env's own limit
    (:func:`episode_limit`); an env without one must be given ``episode_length``. A limit given in
    ``env_kwargs`` above :data:`~macph.spec.MAX_EPISODE_LENGTH` is refused before the env is built."""
    for name in EPISODE_LIMIT_ATTRIBUTES:
        given = (env_kwargs or {}).get(name)
        if isinstance(given, (int, np.integer)) and not isinstance(given, bool):
            if (too_long := episode_length_refusal(int(given), f"env_kwargs.{name}")) is not None:
                raise ConfigError(too_long)
    limit = probe(ref, env_kwargs)[0]
    if limit is None:
        raise ConfigError(
            f"env {ref} has no max_cycles or max_steps to read its episode length from; "
            f"set episode_length (--set episode_length=T) to its time limit"
        )
    return limit


def _close(env: Any) -> None:
    close = getattr(env, "close", None)
    if callable(close):
        try:
            close()
        except Exception:  # noqa: BLE001 - closing a probe must not fail a training
            pass


# ---------------------------------------------------------------------------------------------- spaces
@dataclass(frozen=True)
class AgentSpace:
    """How one agent's spaces map onto the padded interface."""

    name: str
    """The agent's name in the env."""
    obs_size: int
    """Flattened observation size (before padding)."""
    obs_flatten: bool
    """Whether observations need ``gymnasium.spaces.flatten`` (a non-Box space)."""
    act_kind: str
    """``discrete`` or ``box``."""
    act_size: int
    """Action slots the agent really has (n of Discrete(n), d of Box((d,)))."""
    act_start: int = 0
    """Discrete: the ``start`` of the space (the env's action is ``start + argmax``)."""
    low: np.ndarray | None = None
    """Box: the lower bound, float ``[d]``."""
    high: np.ndarray | None = None
    """Box: the upper bound, float ``[d]``."""
    dtype: Any = None
    """Box: the action dtype the env expects."""
    obs_space: Any = None
    """The agent's observation space (for flattening)."""

    def describe(self) -> dict[str, Any]:
        """Plain-data record (meta.json)."""
        act = f"Discrete({self.act_size}, start={self.act_start})" if self.act_kind == "discrete" else "Box"
        if self.act_kind == "box":
            act = f"Box({self.low.tolist()}, {self.high.tolist()}, ({self.act_size},))"  # type: ignore[union-attr]
        return {"name": self.name, "obs_size": self.obs_size, "action": act}


def _agent_space(env: Any, agent: str) -> AgentSpace:
    from gymnasium import spaces

    obs_space = env.observation_space(agent)
    act_space = env.action_space(agent)
    if isinstance(obs_space, spaces.Box):
        if not np.issubdtype(obs_space.dtype, np.number):
            raise ConfigError(f"agent {agent!r}: observation space {obs_space} is not numeric")
        obs_size, flatten = int(np.prod(obs_space.shape, dtype=np.int64)), False
    else:
        try:
            obs_size, flatten = int(spaces.flatdim(obs_space)), True
        except (NotImplementedError, ValueError, TypeError):
            raise ConfigError(
                f"agent {agent!r}: observation space {obs_space} cannot be flattened to a vector "
                f"(Box, Discrete, MultiDiscrete, MultiBinary, Tuple and Dict can)"
            ) from None
    if obs_size < 1:
        raise ConfigError(f"agent {agent!r}: observation space {obs_space} is empty")
    if isinstance(act_space, spaces.Discrete):
        if int(act_space.n) < 1:
            raise ConfigError(f"agent {agent!r}: action space {act_space} has no action")
        return AgentSpace(
            agent, obs_size, flatten, "discrete", int(act_space.n), int(act_space.start), obs_space=obs_space
        )
    if isinstance(act_space, spaces.Box):
        if len(act_space.shape) != 1 or act_space.shape[0] < 1:
            raise ConfigError(
                f"agent {agent!r}: action space {act_space} is not a vector Box(low, high, (d,)); "
                f"only Discrete and 1-D Box actions are supported"
            )
        if not np.issubdtype(act_space.dtype, np.floating):
            raise ConfigError(f"agent {agent!r}: action space {act_space} is not a floating-point Box")
        low, high = np.asarray(act_space.low, np.float64), np.asarray(act_space.high, np.float64)
        if not (np.isfinite(low).all() and np.isfinite(high).all()):
            raise ConfigError(
                f"agent {agent!r}: action space {act_space} is unbounded; the tanh action head needs finite "
                f"low and high (it acts with low + (high - low) * (tanh(z) + 1) / 2)"
            )
        return AgentSpace(
            agent,
            obs_size,
            flatten,
            "box",
            int(act_space.shape[0]),
            low=low,
            high=high,
            dtype=act_space.dtype,
            obs_space=obs_space,
        )
    raise ConfigError(
        f"agent {agent!r}: action space {act_space} is not supported; "
        f"only Discrete(n) and Box(low, high, (d,)) actions are (MultiDiscrete, Dict, Tuple, ... are not)"
    )


def spec_of(spaces: Sequence[AgentSpace], episode_length: int) -> EnvSpec:
    """The padded :class:`~macph.spec.EnvSpec` of agents ``spaces``: the largest observation and action sizes, the
    padded action slots, each agent's action kind and its box's bounds (0 on padding and Discrete slots)."""
    od = max(s.obs_size for s in spaces)
    ad = max(s.act_size for s in spaces)
    mask = tuple(tuple(k < s.act_size for k in range(ad)) for s in spaces)
    kinds = tuple("box" if s.act_kind == "box" else "discrete" for s in spaces)

    def bound(s: AgentSpace, which: np.ndarray | None) -> tuple[float, ...]:
        own = [float(v) for v in which] if s.act_kind == "box" and which is not None else [0.0] * s.act_size
        return tuple(own + [0.0] * (ad - s.act_size))

    return EnvSpec(
        n_agents=len(spaces),
        obs_dim=od,
        act_heads=(ad,),
        episode_length=int(episode_length),
        act_mask=None if all(all(row) for row in mask) else mask,
        act_spaces=kinds,
        act_low=tuple(bound(s, s.low) for s in spaces),
        act_high=tuple(bound(s, s.high) for s in spaces),
    )


def describe_spaces(agents: list[AgentSpace]) -> list[dict[str, Any]]:
    """Per-agent plain-data description (agent name, observation size, action space)."""
    return [a.describe() for a in agents]


def _space_signature(sp: AgentSpace) -> tuple:
    """What must stay the same across phases: the agent's padded sizes and its action mapping."""
    box = (sp.low.tolist(), sp.high.tolist(), str(np.dtype(sp.dtype))) if sp.act_kind == "box" else None  # type: ignore[union-attr]
    return (sp.name, sp.obs_size, sp.obs_flatten, sp.act_kind, sp.act_size, sp.act_start, box)


def check_sizes(num_worlds: object, reward: str) -> None:
    """The checks every vectorised third-party env makes of its arguments (ExternalVecEnv, VmasVecEnv)."""
    if isinstance(num_worlds, bool) or not isinstance(num_worlds, (int, np.integer)) or num_worlds < 1:
        raise ValueError(f"num_worlds must be an int >= 1, got {num_worlds!r}")
    if reward not in ("own", "team"):
        raise ConfigError(f"reward must be 'own' or 'team', got {reward!r}")


def _callable_name(f: Any) -> str:
    return f if isinstance(f, str) else getattr(f, "__module__", "?") + ":" + getattr(f, "__qualname__", repr(f))


def make_external(env: str | Callable[..., Any], num_worlds: int, seed: int, **kwargs: Any) -> ExternalVecEnv:
    """The batched worlds of a third-party ``env``: a :class:`~macph.envs.vmas_env.VmasVecEnv` (one batched VMAS
    simulation) for ``vmas:<scenario>``, else an :class:`ExternalVecEnv` of PettingZoo copies; ``kwargs`` as theirs."""
    batched = _batched(env)
    if batched is not None:
        return batched[1](env, num_worlds, seed, **kwargs)
    return ExternalVecEnv(env, num_worlds, seed, **kwargs)


def random_returns(
    env: str | Callable[..., Any],
    episodes: int = 200,
    seed: int = 123,
    episode_length: int | None = None,
    env_kwargs: Mapping[str, Any] | None = None,
) -> np.ndarray:
    """The uniform random policy's returns on a third-party env, the baseline a learning curve is read against:
    ``[episodes]`` float64, each the mean over agents of each agent's summed reward (what ``returns.npy``
    records). Every agent acts uniformly at random at every step: a ``Box`` action uniform in its box, a
    ``Discrete`` one uniform over its values (the arg-max of uniform slots). The episodes run as one batch of
    ``episodes`` worlds (seeds as :func:`seed_for` of ``seed``); ``episode_length`` defaults to the env's limit."""
    vec = make_external(env, episodes, seed, episode_length=episode_length, env_kwargs=dict(env_kwargs or {}))
    spec = vec.spec
    n, width = spec.n_agents, spec.act_heads[0]
    zeros = np.zeros((n, width))
    lo = zeros if spec.act_low is None else np.asarray(spec.act_low, dtype=np.float64)  # [N, A]: 0 unless a box
    hi = zeros if spec.act_high is None else np.asarray(spec.act_high, dtype=np.float64)
    box = np.asarray([[k == "box"] * width for k in spec.act_spaces or ("discrete",) * n])  # [N, A]
    own = np.ones((n, width), bool) if spec.act_mask is None else np.asarray(spec.act_mask)  # [N, A]
    rng = np.random.default_rng(seed)
    vec.reset(0)
    total = np.zeros(episodes)
    for _ in range(spec.episode_length):
        u = rng.random((episodes, n, width))  # [W, N, A]
        act = np.where(box, lo + (hi - lo) * u, u) * own
        total += vec.step(act.astype(np.float32))[1].mean(axis=1)  # rewards [W, N]
    return total


# ---------------------------------------------------------------------------------------------- the env
_WARNED: set[tuple[str, int]] = set()
"""(env, episode_length) pairs whose early truncation was already reported in this process."""

_PHASES_CHECKED: set[str] = set()
"""Non-stationary env configurations whose every phase was already checked in this process (greedy
evaluation builds its worlds anew at every evaluation point)."""


class ExternalVecEnv:
    """W copies of a PettingZoo ``ParallelEnv`` stepped in a Python loop, as a ``VecEnv`` (see the module docstring).

    env: ``module:callable`` (or the callable itself) returning a ParallelEnv; ``env_kwargs`` are passed to it.
    num_worlds: W copies (runs × worlds per run, run-major). seed: the base seed of :func:`seed_for`.
    episode_length: steps per episode; None = the env's own ``max_cycles`` (or ``max_steps``).
    reward: ``own`` or ``team``. render_mode: passed (with ``env_kwargs``) to copy ``render_world`` only.
    log: where the one-time truncation warning goes (stderr by default).
    change_points: episodes at which phases 1, 2, ... start (strictly increasing ints > 0); with ``phases``
    (``len(change_points) + 1`` override mappings of ``env_kwargs``) or ``env_change`` (``module:callable``
    or a callable, ``f(env, phase_index)``), see "Phases" in the module docstring.
    """

    def __init__(
        self,
        env: str | Callable[..., Any],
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
        if callable(env) and not isinstance(env, str):
            factory: Callable[..., Any] = env
            self.ref = getattr(env, "__module__", "?") + ":" + getattr(env, "__qualname__", repr(env))
        else:
            self.ref = str(env)
            factory = load_env_factory(self.ref)
        self.env_kwargs = dict(env_kwargs or {})
        self._factory = factory
        self._setup_phases(phases, change_points, env_change)
        self.num_worlds = int(num_worlds)
        self.seed = int(seed)
        self.reward = reward
        self.name = self.ref
        self.log = log or (lambda msg: print(msg, file=sys.stderr))
        self.render_world = int(render_world) if render_mode is not None else -1
        self.render_mode = render_mode
        self.envs = self._build_copies(0)
        self.phase_index = 0
        """The phase the copies are in."""
        if self.env_change is not None:
            for env in self.envs:
                self._change(env, 0)
        first = self.envs[0]
        self.agents: list[str] = list(first.possible_agents)
        if not self.agents:
            raise ConfigError(f"env {self.ref} has no possible_agents")
        for e in self.envs[1:]:
            if list(e.possible_agents) != self.agents:
                raise ConfigError(f"env {self.ref}: copies disagree on possible_agents; the env must be deterministic")
        self.spaces = [_agent_space(first, a) for a in self.agents]
        if episode_length is None:
            episode_length = episode_limit(first)
            if episode_length is None:
                raise ConfigError(
                    f"env {self.ref} has no max_cycles or max_steps; set episode_length to its time limit"
                )
        if isinstance(episode_length, bool) or int(episode_length) < 1:
            raise ConfigError(f"episode_length must be an integer >= 1, got {episode_length!r}")
        if (too_long := episode_length_refusal(int(episode_length))) is not None:
            raise ConfigError(too_long)
        self.env_limit = episode_limit(first)
        N = len(self.agents)
        od = max(s.obs_size for s in self.spaces)
        ad = max(s.act_size for s in self.spaces)
        self.spec = spec_of(self.spaces, int(episode_length))
        self.n_agents, self.obs_dim, self.act_dim = N, od, ad
        self.episode_length = int(episode_length)
        self.episode = 0
        self.t = self.episode_length  # no episode running until the first reset
        self._act_shape = (self.num_worlds, N, ad)
        self._obs = np.zeros((self.num_worlds, N, od), dtype=np.float32)
        self._gone = np.ones((self.num_worlds, N), dtype=bool)
        self.last_dones = np.zeros((self.num_worlds, N), dtype=np.float32)
        """float32 ``[W, N]``: per-agent terminal flags of the last ``step`` (1 = terminated at or before it)."""
        self._warned_truncation = False
        """This env has warned about an early truncation (see :data:`_WARNED`)."""
        if len(self.change_points):
            self._check_every_phase()

    # -- phases ----------------------------------------------------------------------------------
    def _setup_phases(
        self,
        phases: Sequence[Mapping[str, Any]] | None,
        change_points: Sequence[int],
        env_change: str | Callable[[Any, int], Any] | None,
    ) -> None:
        cps = tuple(change_points or ())
        if any(isinstance(c, bool) or not isinstance(c, (int, np.integer)) for c in cps):
            raise ConfigError(f"change_points must hold ints, got {list(cps)}")
        if any(c <= 0 for c in cps) or any(b <= a for a, b in zip(cps, cps[1:])):
            raise ConfigError(f"change_points must be positive and strictly increasing, got {list(cps)}")
        if phases is not None and env_change is not None:
            raise ConfigError("phases (env_phases) and env_change exclude each other; give one")
        if cps and phases is None and env_change is None:
            raise ConfigError(
                f"change_points {list(cps)} need what changes at them: phases (env_kwargs per phase) or env_change"
            )
        if phases is not None:
            phases = tuple(dict(p) for p in phases)
            if len(phases) != len(cps) + 1:
                raise ConfigError(
                    f"env_phases gives {len(phases)} phase(s) for change_points {list(cps)}: give "
                    f"len(change_points) + 1 = {len(cps) + 1}"
                )
            for k, p in enumerate(phases):
                if "render_mode" in p:
                    raise ConfigError(f"env_phases[{k}] sets render_mode, which macph chooses (render)")
        self.change_points = np.asarray(cps, dtype=np.int64)
        """int64 ``[K]``: episodes at which phases 1..K start."""
        self.phases: tuple[dict[str, Any], ...] | None = phases
        """One ``env_kwargs`` override per phase, or None."""
        self.env_change_ref = None if env_change is None else _callable_name(env_change)
        self.env_change: Callable[[Any, int], Any] | None = None
        if env_change is not None:
            self.env_change = load_env_factory(env_change) if isinstance(env_change, str) else env_change
            if not callable(self.env_change):
                raise ConfigError(f"env_change must be a callable f(env, phase_index), got {env_change!r}")

    @property
    def n_phases(self) -> int:
        """Number of phases (1 for a stationary env)."""
        return len(self.change_points) + 1

    def phase_at(self, episode: int) -> int:
        """Index of the phase that holds in ``episode``."""
        return int(np.searchsorted(self.change_points, int(episode), side="right"))

    def phase_kwargs(self, k: int) -> dict[str, Any]:
        """The keyword arguments phase ``k``'s copies are built with: ``{**env_kwargs, **phases[k]}``."""
        return {**self.env_kwargs, **self.phases[k]} if self.phases is not None else dict(self.env_kwargs)

    def _build_copies(self, k: int) -> list[Any]:
        base = self.phase_kwargs(k)
        return [
            _build(
                self.ref, self._factory, {**base, "render_mode": self.render_mode} if w == self.render_world else base
            )
            for w in range(self.num_worlds)
        ]

    def _change(self, env: Any, k: int) -> None:
        try:
            self.env_change(env, k)  # type: ignore[misc]
        except Exception as exc:  # noqa: BLE001 - the user's callable may raise anything
            raise ConfigError(
                f"env_change {self.env_change_ref}(env, {k}) raised {type(exc).__name__}: {exc}"
            ) from None

    def _check_spaces(self, env: Any, k: int) -> list[AgentSpace]:
        """The agents and spaces of ``env`` in phase ``k``, refused unless they are phase 0's."""
        how = f"env_kwargs {self.phase_kwargs(k)}" if self.phases is not None else f"env_change {self.env_change_ref}"
        agents = list(env.possible_agents)
        if agents != self.agents:
            raise ConfigError(
                f"env {self.ref} in phase {k} ({how}) has possible_agents {agents}, phase 0 has {self.agents}; "
                f"the agents must stay the same across phases"
            )
        spaces = [_agent_space(env, a) for a in agents]
        for old, new in zip(self.spaces, spaces):
            if _space_signature(old) != _space_signature(new):
                raise ConfigError(
                    f"env {self.ref} in phase {k} ({how}) changes agent {old.name!r}'s spaces "
                    f"({old.describe()} in phase 0, {new.describe()} in phase {k}); observation and action "
                    f"spaces must stay the same across phases"
                )
        return spaces

    def _check_every_phase(self) -> None:
        """Build one probe copy per later phase and check its agents and spaces (once per process)."""
        key = json.dumps([self.ref, self.env_kwargs, self.phases, self.env_change_ref], sort_keys=True, default=repr)
        if key in _PHASES_CHECKED:
            return
        for k in range(1, self.n_phases):
            if self.phases is not None and self.phase_kwargs(k) == self.phase_kwargs(0):
                continue
            probe = _build(self.ref, self._factory, self.phase_kwargs(k if self.phases is not None else 0))
            try:
                if self.env_change is not None:
                    self._change(probe, k)
                self._check_spaces(probe, k)
            finally:
                _close(probe)
        _PHASES_CHECKED.add(key)

    def _enter_phase(self, k: int) -> None:
        """Put every copy into phase ``k`` (an episode boundary): rebuild them, or call ``env_change``."""
        if k == self.phase_index:
            return
        if self.env_change is not None:
            for env in self.envs:
                self._change(env, k)
        elif self.phase_kwargs(k) != self.phase_kwargs(self.phase_index):
            self.close()
            self.envs = self._build_copies(k)
        self.spaces = self._check_spaces(self.envs[0], k)
        self.phase_index = k
        self.env_limit = episode_limit(self.envs[0])  # a phase may change it: the truncation warning names this one

    # -- interface -------------------------------------------------------------------------------
    def describe(self) -> dict[str, Any]:
        """Plain-data record of the env and its agents (meta.json)."""
        return {
            "env": self.ref,
            "env_kwargs": dict(self.env_kwargs),
            "reward": self.reward,
            "agents": describe_spaces(self.spaces),
            "env_episode_limit": self.env_limit,
            **(
                {
                    "change_points": self.change_points.tolist(),
                    "env_phases": None if self.phases is None else [dict(p) for p in self.phases],
                    "env_change": self.env_change_ref,
                }
                if len(self.change_points) or self.phases is not None or self.env_change is not None
                else {}
            ),
        }

    def _write_obs(self, w: int, i: int, value: Any) -> None:
        sp = self.spaces[i]
        if sp.obs_flatten:
            from gymnasium import spaces

            flat = np.asarray(spaces.flatten(sp.obs_space, value), dtype=np.float32).reshape(-1)
        else:
            flat = np.asarray(value, dtype=np.float32).reshape(-1)
        if flat.size != sp.obs_size:
            raise ValueError(
                f"env {self.ref}: agent {sp.name!r} observed {flat.size} values, its space says {sp.obs_size}"
            )
        self._obs[w, i, : sp.obs_size] = flat
        self._obs[w, i, sp.obs_size :] = 0.0

    def reset(self, episode: int = 0) -> np.ndarray:
        """Start episode ``episode`` in every copy (copy w seeded with ``seed_for(seed, w, episode)``), in the
        phase of ``episode``; returns obs float32 ``[W, N, obs_dim]`` (zero-padded)."""
        self._enter_phase(self.phase_at(episode))
        return self._reset_copies(episode)

    def _reset_copies(self, episode: int) -> np.ndarray:
        self.episode = int(episode)
        self.t = 0
        self._obs[...] = 0.0
        self.last_dones[...] = 0.0
        for w, env in enumerate(self.envs):
            out = env.reset(seed=seed_for(self.seed, w, self.episode))
            obs = out[0] if isinstance(out, tuple) else out  # pettingzoo >= 1.23: (obs, infos)
            for i, agent in enumerate(self.agents):
                present = agent in obs
                self._gone[w, i] = not present
                if present:
                    self._write_obs(w, i, obs[agent])
        self.last_dones[self._gone] = 1.0
        return self._obs.copy()

    def reset_evaluation(self, k: int, phase_episode: int | None = None) -> np.ndarray:
        """Start the k-th greedy evaluation episode, seeded as episode ``k`` (so evaluation episodes are
        numbered from 0 and are the same at every evaluation point), in the phase of ``phase_episode``
        (None: the phase the copies are in)."""
        if phase_episode is not None:
            self._enter_phase(self.phase_at(phase_episode))
        return self._reset_copies(k)

    def env_action(self, i: int, act: np.ndarray) -> Any:
        """What the env receives for agent ``i`` from its action vector ``[act_dim]``: the arg-max for Discrete,
        the agent's own slots (the env's units; clipped to the box against rounding) for Box."""
        sp = self.spaces[i]
        p = act[: sp.act_size]
        if sp.act_kind == "discrete":
            return sp.act_start + int(np.argmax(p))
        return np.clip(np.asarray(p, dtype=np.float64), sp.low, sp.high).astype(sp.dtype)

    def step(self, act: np.ndarray) -> tuple[np.ndarray, np.ndarray, bool]:
        """Advance every copy; ``act`` float ``[W, N, act_dim]`` soft action vectors.

        Returns obs float32 ``[W, N, obs_dim]``, reward float32 ``[W, N]`` and ``done`` (True once
        ``episode_length`` steps have been taken). Per-agent terminal flags are in :attr:`last_dones`."""
        if self.t >= self.episode_length:
            raise RuntimeError("episode is over: call reset(episode) before step")
        act = np.asarray(act)
        if act.shape != self._act_shape:
            raise ValueError(f"act must have shape {self._act_shape}, got {act.shape}")
        rew = np.zeros((self.num_worlds, self.n_agents), dtype=np.float64)
        was_gone = self._gone.copy()
        truncated_early = False
        for w, env in enumerate(self.envs):
            live = [i for i in range(self.n_agents) if not self._gone[w, i]]
            if not live:
                continue  # every agent gone: the world stays absorbing until the next reset
            actions = {self.agents[i]: self.env_action(i, act[w, i]) for i in live}
            obs, rewards, terms, truncs, _ = env.step(actions)
            now = set(getattr(env, "agents", self.agents))
            for i in live:
                agent = self.agents[i]
                if agent in obs:
                    self._write_obs(w, i, obs[agent])
                rew[w, i] = float(rewards.get(agent, 0.0))
                if truncs.get(agent, False) and not terms.get(agent, False):
                    self._gone[w, i] = True  # this step bootstraps (done 0); the steps after it absorb
                    truncated_early |= self.t + 1 < self.episode_length
                elif terms.get(agent, False) or agent not in now:  # an agent removed without a flag ends too
                    self.last_dones[w, i] = 1.0
                    self._gone[w, i] = True
        # slots gone before this step: held observation, reward 0, done 1
        self.last_dones[was_gone] = 1.0
        self.t += 1
        key = (self.ref, self.episode_length)
        if truncated_early and not self._warned_truncation and key not in _WARNED:
            self._warned_truncation = True
            _WARNED.add(key)  # said once per process (evaluation worlds are built anew)
            limit = f" (the env's limit is {self.env_limit})" if self.env_limit else ""
            self.log(
                f"warning: env {self.ref} truncated an episode at step {self.t} of episode_length="
                f"{self.episode_length}{limit}; the agents it truncated are absorbing (reward 0, done 1) "
                f"until the episode ends, which is not the env's own dynamics: set episode_length to the "
                f"env's limit"
            )
        if self.reward == "team":
            rew[...] = rew.mean(axis=1, keepdims=True)
        return self._obs.copy(), rew.astype(np.float32), self.t >= self.episode_length

    # -- rendering ---------------------------------------------------------------------------------
    def render(self) -> np.ndarray:
        """RGB frame (uint8 ``[H, W, 3]``) of the copy built with ``render_mode``."""
        if self.render_world < 0:
            raise ConfigError(f"env {self.ref} was built without render_mode")
        try:
            frame = self.envs[self.render_world].render()
        except Exception as exc:  # noqa: BLE001 - the env's renderer may raise anything
            raise ConfigError(f"env {self.ref} could not render: {type(exc).__name__}: {exc}") from None
        arr = np.asarray(frame) if frame is not None else None
        if arr is None or arr.ndim != 3 or arr.shape[-1] not in (3, 4):
            raise ConfigError(f"env {self.ref} does not render rgb_array frames (render() gave {type(frame).__name__})")
        return np.ascontiguousarray(arr[..., :3]).astype(np.uint8, copy=False)

    def close(self) -> None:
        """Close every copy."""
        for env in self.envs:
            _close(env)

    def __getstate__(self) -> dict[str, Any]:
        raise TypeError(
            "ExternalVecEnv is not pickled: third-party envs may not pickle; rebuild it from the config "
            "(every episode starts with a seeded reset)"
        )
