"""The training config: one frozen record of everything a run did.

A run's ``config.yaml`` is :func:`macph.configs.to_dict` of a :class:`TrainConfig`; loading it
back with :func:`load_config` rebuilds the same config (every key and type checked).
"""

from __future__ import annotations

import dataclasses
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal, get_type_hints

import yaml

from macph.adapt.config import AdaptConfig
from macph.buffers.config import PER_RUN_FIELDS
from macph.configs import (
    ITEMS,
    ConfigError,
    DuplicateKeyError,
    check_value,
    dump_yaml,
    from_dict,
    load_yaml,
    merge,
    set_dotted,
    to_dict,
)
from macph.envs.external import EXTERNAL, check_reference
from macph.envs.schedule import (
    PAPER_CHANGE_POINTS,  # the one definition, in the lowest layer that needs it
    Phase,
    paper_schedule,
)
from macph.envs.vec_env import SCENARIO_NAMES as SCENARIOS  # noqa: E402 - scenario names: one definition, in envs
from macph.learner import PRESETS, LearnerConfig, make_preset
from macph.learner.presets import preset_of, switches
from macph.spec import episode_length_refusal

ORIGINAL_EPISODE_LENGTH = 25
"""MPE's episode length in the original code, whose learning starts after batch_size·25 env steps."""

DEVICE_PATTERN = re.compile(r"cpu|cuda(:[0-9]+)?|mps")
"""Devices ``TrainConfig.device`` may name (whether this machine has it is checked when training starts)."""


@dataclass(frozen=True)
class TrainConfig:
    """Everything that defines a training: world, algorithm, schedule, cadence, records."""

    preset: str = "macph"
    """Algorithm preset the learner config was built from (ddpg, maddpg, matd3, mac, map, mah, macph, macph-td3)."""
    scenario: str = "navigation"
    """Scenario: navigation, communication, or their non-stationary variants navigation-ns, communication-ns (external: set by env)."""
    env: str | None = None
    """A third-party PettingZoo ParallelEnv instead of a scenario: 'module:callable' returning it (scenario is then 'external')."""
    env_kwargs: dict[str, Any] = field(default_factory=dict)
    """Keyword arguments of the env callable (env_kwargs.KEY=VALUE; plain YAML values)."""
    reward: Literal["own", "team"] = "own"
    """env only: each agent learns from its own reward (own), or every agent from the mean over agents (team)."""
    env_phases: tuple[dict[str, Any], ...] | None = None
    """env only: a non-stationary env, one env_kwargs override per phase (phase k builds its copies with {**env_kwargs, **env_phases[k]}), len(change_points) + 1 of them, e.g. [{}, {local_ratio: 0.9}]; agents and spaces must stay the same. None = stationary."""
    env_change: str | None = None
    """env only: a non-stationary env changed in place instead: 'module:callable' called as f(env, k) on every copy whenever it enters phase k (phase 0 right after it is built; on resume straight into the phase of the episode), with change_points; excludes env_phases."""
    runs: int = 1
    """Independent runs trained in lockstep as a batch (own seeds, networks, buffers, noise)."""
    episodes: int = 60_000
    """Training episodes per run."""
    seed: int = 0
    """Base seed; every run's streams derive from it and the run index (meta.json says how)."""
    convention: Literal["mpe", "pettingzoo"] = "mpe"
    """Physics/reward convention: mpe = the original MPE (the paper's), pettingzoo = Farama mpe2 v3."""
    envs_per_run: int = 1
    """Worlds per run stepped together (E); with E > 1 each recorded episode is the mean of E parallel episodes."""
    n_agents: int = 3
    """Agents (and landmarks) in navigation; communication always has 2 agents; with env: recorded, the env's own count."""
    episode_length: int = 25
    """Steps per episode (time limit; MPE has no terminal states)."""
    change_points: tuple[int, ...] | None = None
    """Episodes at which the world changes (-ns, or env with env_phases / env_change; without phases obstacles appear at the 1st, 3rd, ... and vanish at the 2nd, 4th, ...); None = the paper's two (times change_scale; -ns only)."""
    change_scale: float = 1.0
    """Factor applied to the paper's change points when change_points is None (quick looks)."""
    phases: tuple[dict[str, Any], ...] | None = field(default=None, metadata={ITEMS: Phase})
    """-ns only: the hidden world of each phase, len(change_points) + 1 mappings of Phase fields (n_obstacles, radius, positions, visible, contact_penalty, obstacles_push_all, damping, mass (one or one per agent), accel, max_speed, landmark_range, landmark_offset, collision_penalty, disabled_agents; omitted fields keep the paper's world), e.g. [{}, {damping: 0.5}, {disabled_agents: [0]}]; recorded in full. None = the paper's phases (no obstacles, two hidden obstacles, none, ... alternating)."""
    learning_starts: int | None = None
    """Transitions per run before the first update; None = batch_size * 25 env steps (the original's 25,600: 1024
    episodes of MPE's 25 steps; the built-in worlds: batch_size * episode_length, as the original)."""
    update_every: int = 100
    """Lockstep env steps between update rounds (the original: one update per agent every 100 steps)."""
    updates_per_round: int = 1
    """Updates per round (each trains every agent once); >1 for BenchMARL-style schedules."""
    eval_every: int = 500
    """Episodes per evaluation point (mean team return of the training episodes since the last point)."""
    greedy_eval_episodes: int = 0
    """Greedy (noise-free) evaluation episodes run at each evaluation point; 0 = none."""
    checkpoint_every: int = 1000
    """Episodes between checkpoints (also written at the end and on Ctrl-C)."""
    save_buffers: bool = False
    """Include the replay buffers in checkpoints (large; needed for bit-exact resume)."""
    threads: int = 1
    """Torch intra-op threads for this process (small networks run fastest on 1; see bench/train_speed.py)."""
    device: str = "cpu"
    """Where networks, optimiser state, noise and batches live: cpu, cuda, cuda:1, mps (replay stays in host
    memory; batches move through pinned memory). A record-only field: other devices change rounding, not what
    is trained."""
    tensorboard: bool = True
    """Write TensorBoard event files (losses, APSN sigma, priority statistics, returns)."""
    learner: LearnerConfig = field(default_factory=lambda: make_preset("macph"))
    """The learner's switches and hyperparameters (resolved from the preset plus overrides)."""
    adapt: AdaptConfig = field(default_factory=AdaptConfig)
    """Responses to a change of the world (resets, replay, warm-up, exploration, a library of worlds' learners) and
    their trigger; the default never responds (docs/readings.md, "Responses to a change")."""

    def __post_init__(self) -> None:
        self._check_external()
        self._check_phases()
        if self.scenario not in SCENARIOS and self.scenario != EXTERNAL:
            raise ConfigError(f"scenario must be one of {list(SCENARIOS)}, got {self.scenario!r}")
        if self.preset not in PRESETS:
            raise ConfigError(f"preset must be one of {sorted(PRESETS)}, got {self.preset!r}")
        for name in (
            "runs",
            "episodes",
            "episode_length",
            "update_every",
            "eval_every",
            "checkpoint_every",
            "threads",
            "envs_per_run",
            "updates_per_round",
        ):
            if getattr(self, name) <= 0:
                raise ConfigError(f"{name} must be > 0, got {getattr(self, name)}")
        if (too_long := episode_length_refusal(self.episode_length)) is not None:
            raise ConfigError(too_long)
        if self.n_agents < 1:
            raise ConfigError(f"n_agents must be >= 1, got {self.n_agents}")
        if self.greedy_eval_episodes < 0:
            raise ConfigError(f"greedy_eval_episodes must be >= 0, got {self.greedy_eval_episodes}")
        if self.learning_starts is not None and self.learning_starts < 0:
            raise ConfigError(f"learning_starts must be >= 0, got {self.learning_starts}")
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise ConfigError(f"seed must be an integer >= 0, got {self.seed!r}")
        if not (0 < self.change_scale < float("inf")):  # also rejects NaN
            raise ConfigError(f"change_scale must be a finite number > 0, got {self.change_scale}")
        if self.change_points is not None and not self.non_stationary and self.change_points:
            if self.env is not None:
                raise ConfigError(
                    f"change_points with env needs what changes at them: env_phases (env_kwargs per phase) or "
                    f"env_change (module:callable), got change_points={list(self.change_points)}"
                )
            raise ConfigError(
                f"change_points is only for the -ns scenarios, got {list(self.change_points)} for {self.scenario}"
            )
        cps = self.resolved_change_points
        if any(c <= 0 for c in cps) or any(b <= a for a, b in zip(cps, cps[1:])):
            raise ConfigError(f"change_points must be positive and strictly increasing, got {list(cps)}")
        if cps and cps[-1] >= self.episodes:
            raise ConfigError(f"change_points must lie inside training (< episodes = {self.episodes}), got {list(cps)}")
        if self.learner.replay.capacity < self.learner.batch_size:
            raise ConfigError(
                f"learner.batch_size ({self.learner.batch_size}) must not exceed the replay capacity "
                f"learner.replay.capacity ({self.learner.replay.capacity})"
            )
        if self.learner.replay.capacity < self.learning_start_transitions:
            raise ConfigError(
                f"learning_starts ({self.learning_start_transitions}) exceeds learner.replay.capacity "
                f"({self.learner.replay.capacity}): the buffer never holds that many transitions, so "
                f"training would never update"
            )
        if self.learning_start_transitions < self.learner.batch_size:
            raise ConfigError(
                f"learning_starts ({self.learning_start_transitions}) must be >= learner.batch_size "
                f"({self.learner.batch_size}): a batch is drawn from what the buffer holds"
            )
        self._check_per_run()
        self._check_adapt()
        self._check_label()
        if not isinstance(self.device, str) or not DEVICE_PATTERN.fullmatch(self.device):
            raise ConfigError(f"device must be cpu, cuda, cuda:<index> or mps, got {self.device!r}")

    def _check_label(self) -> None:
        """The preset label must not name one algorithm while the learner's switches are another's
        (``--preset maddpg --set learner.critic_loss=huber`` is MAH): records and reports go by the label.
        A learner that equals no preset is a custom configuration under its label (reports say how it differs)."""
        mine = switches(self.learner)
        other = preset_of(mine, prefer=self.preset)
        if other is not None and other != self.preset:
            ref = switches(make_preset(self.preset))
            diff = ", ".join(f"learner.{k}={mine[k]}" for k in mine if mine[k] != ref[k])
            raise ConfigError(
                f"preset {self.preset!r} with {diff} is preset {other!r}: use --preset {other} (so the run is "
                f"recorded and reported as what it trains)"
            )

    def _check_per_run(self) -> None:
        """A per-run value (a list, :data:`PER_RUN_FIELDS`) gives exactly one value per run."""
        for key in PER_RUN_FIELDS:
            node: object = self
            for part in key.split("."):
                node = getattr(node, part)
            if isinstance(node, (tuple, list)) and len(node) != self.runs:
                raise ConfigError(
                    f"{key} gives {len(node)} per-run values for runs = {self.runs}; give one value or {self.runs}"
                )

    def _check_phases(self) -> None:
        """``phases`` (-ns only): one mapping of :class:`~macph.envs.schedule.Phase` fields per phase, each
        key a Phase field and each value valid for the scenario; normalised to the full Phase record."""
        if self.phases is None:
            return
        if self.env is not None:
            raise ConfigError(
                "phases is for the built-in -ns scenarios; a third-party env changes through env_phases "
                "(env_kwargs per phase) or env_change (module:callable)"
            )
        if not self.scenario.endswith("-ns"):
            raise ConfigError(
                f"phases is only for the -ns scenarios (navigation-ns, communication-ns), got it for {self.scenario}"
            )
        if isinstance(self.phases, (str, bytes, dict)) or not isinstance(self.phases, (tuple, list)):
            raise ConfigError(f"phases must be a list of mappings of Phase fields, got {self.phases!r}")
        valid = [f.name for f in dataclasses.fields(Phase)]
        hints = get_type_hints(Phase)
        built = []
        for k, d in enumerate(self.phases):
            if not isinstance(d, dict):
                raise ConfigError(f"phases[{k}] must be a mapping of Phase fields ({', '.join(valid)}), got {d!r}")
            for key in d:
                if key not in valid:
                    raise ConfigError(f"phases[{k}] has unknown key {key!r}; valid keys: {', '.join(valid)}")
            # each value's type first, from Phase's annotations (so a new Phase field is checked too), then Phase's rules
            typed = {key: check_value(v, hints[key], f"phases[{k}].{key}") for key, v in d.items()}
            try:
                built.append(Phase.from_dict(typed))
            except (ValueError, TypeError) as exc:
                raise ConfigError(f"phases[{k}]: {exc}") from None
        cps = self.resolved_change_points
        if len(built) != len(cps) + 1:
            raise ConfigError(
                f"phases gives {len(built)} phase(s) for change_points {list(cps)}: give len(change_points) + 1 = "
                f"{len(cps) + 1}"
            )
        n, collide = (self.n_agents, True) if self.base_scenario == "navigation" else (2, False)
        for k, ph in enumerate(built):
            bad = [i for i in ph.disabled_agents if i >= n]
            if bad:
                raise ConfigError(
                    f"phases[{k}].disabled_agents names agent(s) {bad}; {self.scenario} has {n} agents (0..{n - 1})"
                )
            if isinstance(ph.mass, tuple) and len(ph.mass) != n:
                raise ConfigError(
                    f"phases[{k}].mass gives {len(ph.mass)} per-agent values; {self.scenario} has {n} agents"
                )
            if ph.collision_penalty != 1.0 and not collide:
                raise ConfigError(
                    f"phases[{k}].collision_penalty={ph.collision_penalty} would change nothing: "
                    f"{self.base_scenario} agents never collide with each other"
                )
        object.__setattr__(self, "phases", tuple(ph.to_dict() for ph in built))

    @property
    def resolved_phases(self) -> tuple[Phase, ...]:
        """The phases of a -ns scenario's schedule: :attr:`phases`, or the paper's (no obstacles, two hidden
        obstacles, no obstacles; more change points keep alternating). Empty for the others."""
        if self.env is not None or not self.non_stationary:
            return ()
        if self.phases is not None:
            return tuple(Phase.from_dict(d) for d in self.phases)
        paper = paper_schedule(self.scenario, seed=0)
        n = len(self.resolved_change_points) + 1
        return tuple(paper.phases[0] if k % 2 == 0 else paper.phases[1] for k in range(n))

    def _check_env_phases(self) -> None:
        """``env_phases`` / ``env_change`` (a non-stationary third-party env): with ``change_points``, one
        plain-data override mapping per phase, or a ``module:callable``; they exclude each other."""
        if self.env_phases is not None and self.env_change is not None:
            raise ConfigError(
                "env_phases and env_change exclude each other: env_phases rebuilds the copies with each "
                "phase's env_kwargs, env_change changes them in place; give one"
            )
        name = "env_phases" if self.env_phases is not None else "env_change"
        if self.env_change is not None:
            if not isinstance(self.env_change, str):
                raise ConfigError(f"env_change must be a 'module:callable' string, got {self.env_change!r}")
            try:
                check_reference(self.env_change)
            except ConfigError:
                raise ConfigError(
                    f"env_change must be 'module:callable' (called as f(env, phase_index)), got {self.env_change!r}"
                ) from None
        if self.change_points is None:
            raise ConfigError(
                f"{name} needs change_points: the episodes at which phases 1, 2, ... start (--set change_points=[...])"
            )
        if self.env_phases is None:
            return
        phases = self.env_phases
        if isinstance(phases, (str, bytes, dict)) or not isinstance(phases, (tuple, list)):
            raise ConfigError(f"env_phases must be a list of env_kwargs mappings, one per phase, got {phases!r}")
        for k, d in enumerate(phases):
            if not isinstance(d, dict) or not all(isinstance(key, str) for key in d):
                raise ConfigError(f"env_phases[{k}] must be a mapping of keyword names to values, got {d!r}")
            if "render_mode" in d:
                raise ConfigError(f"env_phases[{k}] sets render_mode, which macph chooses (render)")
            try:
                if yaml.safe_load(yaml.safe_dump(d)) != d:
                    raise yaml.YAMLError
            except yaml.YAMLError:
                raise ConfigError(
                    f"env_phases[{k}] must hold plain YAML values (numbers, strings, booleans, lists, mappings), "
                    f"got {d!r}"
                ) from None
        if len(phases) != len(self.change_points) + 1:
            raise ConfigError(
                f"env_phases gives {len(phases)} phase(s) for change_points {list(self.change_points)}: give "
                f"len(change_points) + 1 = {len(self.change_points) + 1}"
            )
        object.__setattr__(self, "env_phases", tuple(dict(d) for d in phases))

    def _check_external(self) -> None:
        """``env``, ``env_kwargs``, ``reward``, ``env_phases`` and ``env_change`` (a third-party env,
        :mod:`macph.envs.external`): ``env`` and a built-in scenario exclude each other, and the others
        need ``env``."""
        if self.env is None:
            for name in ("env_phases", "env_change"):
                if getattr(self, name) is not None:
                    raise ConfigError(
                        f"{name} needs env (module:callable); the built-in -ns scenarios change through phases"
                    )
            if self.scenario == EXTERNAL:
                raise ConfigError(
                    "scenario 'external' is recorded for runs on a third-party env: set env=module:callable"
                )
            if self.env_kwargs:
                raise ConfigError(
                    f"env_kwargs needs env (module:callable), got {self.env_kwargs!r} for {self.scenario}"
                )
            if self.reward != "own":
                raise ConfigError(
                    f"reward={self.reward!r} needs env (module:callable); the built-in scenarios' rewards "
                    f"follow the convention ({self.convention})"
                )
            return
        if not isinstance(self.env, str):
            raise ConfigError(f"env must be a 'module:callable' string, got {self.env!r}")
        check_reference(self.env)
        if self.scenario != EXTERNAL:
            raise ConfigError(
                f"env and scenario exclude each other: with env={self.env} the scenario is recorded as "
                f"'external', got scenario={self.scenario!r}"
            )
        if not isinstance(self.env_kwargs, dict) or not all(isinstance(k, str) for k in self.env_kwargs):
            raise ConfigError(f"env_kwargs must be a mapping of keyword names to values, got {self.env_kwargs!r}")
        try:  # the record is YAML: values must be plain data
            if yaml.safe_load(yaml.safe_dump(self.env_kwargs)) != self.env_kwargs:
                raise yaml.YAMLError
        except yaml.YAMLError:
            raise ConfigError(
                f"env_kwargs must hold plain YAML values (numbers, strings, booleans, lists, mappings), "
                f"got {self.env_kwargs!r}"
            ) from None
        if self.reward not in ("own", "team"):
            raise ConfigError(f"reward must be one of ['own', 'team'], got {self.reward!r}")
        for name, default in (("convention", "mpe"),):  # n_agents: the trainer records the env's own count
            if getattr(self, name) != default:
                raise ConfigError(
                    f"{name} is for the built-in scenarios; an env's agents and rules are its own "
                    f"(got {name}={getattr(self, name)!r} with env={self.env})"
                )
        if self.env_phases is not None or self.env_change is not None:
            self._check_env_phases()

    @property
    def non_stationary(self) -> bool:
        """Whether the world has a change-point schedule: a -ns scenario, or an env with env_phases or env_change."""
        if self.env is not None:
            return self.env_phases is not None or self.env_change is not None
        return self.scenario.endswith("-ns")

    @property
    def base_scenario(self) -> str:
        """The scenario without its ``-ns`` suffix."""
        return self.scenario.removesuffix("-ns")

    def _check_adapt(self) -> None:
        """``adapt.trigger=oracle`` needs change points to be told."""
        if self.adapt.trigger == "oracle" and not self.resolved_change_points:  # a detector needs none
            raise ConfigError(
                "adapt.trigger=oracle responds at the schedule's change points, and this training has none "
                "(a -ns scenario, or env with env_phases / env_change, gives them)"
            )

    @property
    def resolved_change_points(self) -> tuple[int, ...]:
        """Change points actually used (empty for standard scenarios)."""
        if not self.non_stationary:
            return ()
        if self.change_points is not None:
            return tuple(self.change_points)
        if self.env is not None:  # refused by _check_env_phases; says () while it is being checked
            return ()
        return tuple(max(1, round(c * self.change_scale)) for c in PAPER_CHANGE_POINTS[self.scenario])

    @property
    def learning_start_transitions(self) -> int:
        """Transitions per run before learning (the original: batch_size * episode_length)."""
        if self.learning_starts is not None:
            return self.learning_starts
        # an env's own episodes may be long (SISL: 500 steps): the original's count of env steps, not of episodes
        steps = self.episode_length if self.env is None else ORIGINAL_EPISODE_LENGTH
        return self.learner.batch_size * steps

    @property
    def total_steps(self) -> int:
        """Env steps per run over the whole training."""
        return self.episodes * self.episode_length


def build_config(
    preset: str = "macph",
    scenario: str | None = None,
    base: dict | None = None,
    overrides: dict[str, object] | None = None,
) -> TrainConfig:
    """Resolve a :class:`TrainConfig` from a preset, a plain-data base (YAML file) and dotted overrides.

    The learner starts from the preset's switches; ``base['learner']`` and ``learner.*`` overrides
    refine it. Unknown keys, wrong types and invalid values raise :class:`ConfigError`.
    ``scenario`` None: ``external`` when the data name an ``env``, else ``navigation``. A config with an
    ``env`` and no ``episode_length`` takes the env's own limit (its ``max_cycles``; the env is built once).
    """
    data: dict = {"preset": preset} if scenario is None else {"preset": preset, "scenario": scenario}
    data = merge(data, base or {})
    for key, value in (overrides or {}).items():
        set_dotted(data, key, value)
    if "scenario" not in data:
        data["scenario"] = EXTERNAL if data.get("env") is not None else "navigation"
    if isinstance(data.get("env"), str) and data.get("scenario") == EXTERNAL and "episode_length" not in data:
        from macph.envs.external import default_episode_length

        kwargs = data.get("env_kwargs") or {}
        if not isinstance(kwargs, dict):
            raise ConfigError(f"env_kwargs must be a mapping of keyword names to values, got {kwargs!r}")
        first = (data.get("env_phases") or [{}])[0] if isinstance(data.get("env_phases"), (list, tuple)) else {}
        if isinstance(first, dict):  # the episode length of phase 0 (every phase keeps it)
            kwargs = {**kwargs, **first}
        data["episode_length"] = default_episode_length(data["env"], kwargs)
    preset_name = data.get("preset", preset)
    if not isinstance(preset_name, str) or preset_name not in PRESETS:
        raise ConfigError(f"preset must be one of {sorted(PRESETS)}, got {preset_name!r}")
    learner_over = data.get("learner") or {}
    if not isinstance(learner_over, dict):
        raise ConfigError(f"learner must be a mapping of LearnerConfig fields, got {learner_over!r}")
    learner_data = merge(to_dict(make_preset(preset_name)), learner_over)
    data["learner"] = from_dict(LearnerConfig, learner_data, "learner")
    return from_dict(TrainConfig, data)


LEGACY_READINGS = {("replay", "recent_weight"): "one", ("apsn", "sample"): False}
"""Readings whose default changed (docs/readings.md R1, R2): a run record without the field was
trained under the value given here, which is what loading it restores."""


def legacy_readings(data: dict) -> dict[str, object]:
    """Fill, in place, the readings a saved config predates (:data:`LEGACY_READINGS`, and for a third-party env
    ``learner.action: softmax``, its only head before tanh heads); returns ``{dotted field: value}`` for each one
    filled (empty for records written since)."""
    learner = data.get("learner")
    filled: dict[str, object] = {}
    if not isinstance(learner, dict):
        return filled
    if data.get("env") is not None and "action" not in learner:
        learner["action"] = "softmax"
        filled["learner.action"] = "softmax"
    for (section, name), value in LEGACY_READINGS.items():
        sub = learner.setdefault(section, {})
        if isinstance(sub, dict) and name not in sub:
            sub[name] = value
            filled[f"learner.{section}.{name}"] = value
    return filled


def load_config(path: str | Path, notes: list[str] | None = None) -> TrainConfig:
    """Read a run's ``config.yaml`` back into a :class:`TrainConfig`.

    A record written before a reading's default changed loads with the reading it was trained under
    (:func:`legacy_readings`); ``notes``, when given, receives one line saying which."""
    data = read_yaml(path)
    if "learner" in data and isinstance(data["learner"], dict):
        data = dict(data)
        filled = legacy_readings(data)
        if filled and notes is not None:
            notes.append(
                f"{path} predates the current readings; it was trained under "
                + ", ".join(f"{k}={to_dict(v)}" for k, v in filled.items())
            )
        data["learner"] = from_dict(LearnerConfig, data["learner"], "learner")
    return from_dict(TrainConfig, data)


RECORD_ONLY_FIELDS = ("greedy_eval_episodes", "checkpoint_every", "save_buffers", "threads", "tensorboard", "device")
"""TrainConfig fields that change what is recorded or how fast, never what is trained."""


def training_identity(cfg: TrainConfig) -> dict:
    """What a run trained, as plain data: the config without :data:`RECORD_ONLY_FIELDS`,
    ``learner.update_threads``, ``learner.compile`` and the settings that the chosen switches never read (replay readings
    under uniform replay, the recent part under prioritised replay, APSN under Gumbel exploration).
    Two configs with equal identities train the same runs (bit for bit at the same thread counts;
    other thread counts, and the compiled update, change only floating-point rounding)."""
    data = to_dict(cfg)
    for name in RECORD_ONLY_FIELDS:
        data.pop(name, None)
    if cfg.env is None:  # the built-in scenarios' identities are what they were before env existed
        for name in ("env", "env_kwargs", "reward"):
            data.pop(name, None)
    else:  # the env decides its agents (n_agents is only its record)
        data.pop("n_agents", None)
    for name in ("phases", "env_phases", "env_change"):  # and what they were before phases existed
        if data.get(name) is None:
            data.pop(name, None)
    if data.get("adapt") == to_dict(AdaptConfig()):  # never responds: the identity of before the responses
        data.pop("adapt", None)
    learner = data["learner"]
    learner.pop("update_threads", None)
    learner.pop("compile", None)
    replay = learner["replay"]
    if replay["kind"] == "uniform":
        learner["replay"] = {"kind": "uniform", "capacity": replay["capacity"]}
    elif replay["kind"] == "prioritised":
        for name in ("recent", "recent_weight", "staging"):
            replay.pop(name, None)
    if learner["exploration"] != "param_noise":
        learner["apsn"] = {"layer_norm": learner["apsn"]["layer_norm"]}
    action = learner.get("action", "softmax")
    if action == "softmax" or (cfg.env is None and "tanh" not in action):  # softmax heads only: as before tanh heads
        learner.pop("action", None)
        learner.pop("action_noise", None)
    return data


def config_digest(cfg: TrainConfig) -> str:
    """sha256 of :func:`training_identity` (canonical JSON): a run's identity in a few characters."""
    import hashlib
    import json

    return hashlib.sha256(json.dumps(training_identity(cfg), sort_keys=True).encode()).hexdigest()


def read_yaml(path: str | Path) -> dict:
    """Load a YAML mapping, with a clear error for a missing or malformed file."""
    path = Path(path)
    try:
        data = load_yaml(path.read_bytes().decode("utf-8"))
    except FileNotFoundError:
        raise ConfigError(f"config file {path} does not exist") from None
    except IsADirectoryError:
        raise ConfigError(f"config file {path} is a directory, not a YAML file") from None
    except UnicodeDecodeError as exc:
        raise ConfigError(f"config file {path} is not UTF-8 text (byte {exc.start})") from None
    except OSError as exc:
        raise ConfigError(f"config file {path} cannot be read: {exc.strerror}") from None
    except yaml.YAMLError as exc:
        line = getattr(getattr(exc, "problem_mark", None), "line", None)
        where = f" (line {line + 1})" if line is not None else ""
        detail = f": {exc.problem}" if isinstance(exc, DuplicateKeyError) else ""
        raise ConfigError(f"config file {path} is not valid YAML{where}{detail}") from None
    if data is None:
        return {}
    if not isinstance(data, dict):
        raise ConfigError(f"config file {path} must hold a mapping of config keys, got {type(data).__name__}")
    return data


def expand_dotted(data: dict, source: str) -> dict:
    """A config file's mapping with its dotted keys (``learner.replay.capacity: 2000``) nested like the others;
    a field given both ways is refused (YAML would otherwise keep one silently)."""
    out: dict = {k: v for k, v in data.items() if not (isinstance(k, str) and "." in k)}
    for key, value in data.items():
        if not (isinstance(key, str) and "." in key):
            continue
        node = out
        parts = key.split(".")
        for part in parts[:-1]:
            node = node.setdefault(part, {})
            if not isinstance(node, dict):
                raise ConfigError(f"{source}: {key}: {part} is not a group of fields")
        if parts[-1] in node:
            raise ConfigError(f"{source}: {key} is given twice (dotted and nested)")
        node[parts[-1]] = value
    return out


def dump_config(cfg: TrainConfig) -> str:
    """The YAML text of a config (its run record)."""
    return dump_yaml(to_dict(cfg))


def replace(cfg: TrainConfig, **changes) -> TrainConfig:
    """A copy of ``cfg`` with fields changed (validated again)."""
    return dataclasses.replace(cfg, **changes)
