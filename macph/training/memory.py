"""How much memory a training needs, estimated before anything is allocated.

A configuration that cannot fit (``--episodes 1e11``, ``--runs 1e8``, ``replay.capacity=1e12``,
``n_agents=1e5``, ``hidden=1e7``) is refused with the estimate, the part that needs most with the fields
that size it, and the machine's available memory, before the run directory is created. The estimate
counts what grows with the configuration: the replay rings and sum-trees as far as training fills them
(they are lazily mapped), the return records (team and per agent), the batched worlds' geometry (the
greedy evaluation's too), the networks with their gradients, Adam moments, targets and APSN copy, and
the largest tensors of one update. Threads are bounded too: :func:`check_threads`. It is an estimate (within a factor of about 2 of the resident size),
which is all a refusal needs.
"""

from __future__ import annotations

import os

from macph.configs import ConfigError
from macph.envs.scenarios import Communication, Navigation
from macph.spec import EnvSpec
from macph.training.config import TrainConfig

__all__ = [
    "available_bytes",
    "check_memory",
    "check_threads",
    "estimate_bytes",
    "logical_cores",
    "memory_terms",
    "replay_reserve_bytes",
    "total_bytes",
]


def available_bytes() -> int | None:
    """``MemAvailable`` of ``/proc/meminfo`` (Linux), else physical memory, else None."""
    try:
        with open("/proc/meminfo") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    try:
        return os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    except (ValueError, OSError, AttributeError):
        return None


def total_bytes() -> int | None:
    """``MemTotal + SwapTotal`` of ``/proc/meminfo``: the most address space one allocation may reserve."""
    try:
        vals = {}
        with open("/proc/meminfo") as fh:
            for line in fh:
                key, _, rest = line.partition(":")
                vals[key] = int(rest.split()[0]) * 1024
        return vals["MemTotal"] + vals.get("SwapTotal", 0)
    except (OSError, KeyError, ValueError, IndexError):
        return None


def _sizes(cfg: TrainConfig, spec: EnvSpec | None) -> tuple[int, int, int, int]:
    """``(N, obs_dim, act_dim, entities per world)`` of ``cfg``'s world; a third-party env's come from its
    ``spec`` (its worlds are Python objects of their own, counted as no entities)."""
    if spec is not None:
        return spec.n_agents, spec.obs_dim, spec.act_dim, 0
    sc = Navigation(cfg.n_agents) if cfg.base_scenario == "navigation" else Communication()
    slots = max((p.n_obstacles for p in cfg.resolved_phases), default=0)  # obstacle slots (paper: two)
    entities = sc.n_agents + sc.n_landmarks + slots
    return sc.n_agents, sc.base_obs_dim, sum(sc.act_heads), entities


def replay_reserve_bytes(cfg: TrainConfig, spec: EnvSpec | None = None) -> int:
    """Address space the replay rings and trees reserve at once (``capacity`` slots, touched or not)."""
    N, od, ad, _ = _sizes(cfg, spec)
    L = cfg.learner
    trees = 2 * 2 * 8 * L.agent_groups(N) if L.replay.kind != "uniform" else 0  # two nodes a leaf, leaves rounded up
    return L.replay.capacity * cfg.runs * (N * (2 * od + ad + 2) * 4 + trees)


def memory_terms(cfg: TrainConfig, spec: EnvSpec | None = None) -> dict[str, tuple[int, str]]:
    """What the training of ``cfg`` holds at its peak, by part: ``{part: (bytes, the fields that size it)}``
    (see the module docstring); ``spec``: the sizes of a third-party env (``cfg.env``)."""
    N, od, ad, entities = _sizes(cfg, spec)
    R, E, L = cfg.runs, cfg.envs_per_run, cfg.learner
    W = R * E
    agents = "" if cfg.env is not None else f", n_agents={cfg.n_agents}"
    # replay: the ring fills as far as training writes it; float32 rows, float64 trees (2 nodes a leaf)
    filled = min(L.replay.capacity, cfg.episodes * cfg.episode_length * E)
    row = N * (2 * od + ad + 2) * 4
    groups = L.agent_groups(N)
    trees = 2 * 8 * groups if L.replay.kind != "uniform" else 0
    fill = (
        f"learner.replay.capacity={L.replay.capacity}"
        if filled == L.replay.capacity
        else (f"episodes={cfg.episodes} x episode_length={cfg.episode_length} x envs_per_run={E}")
    )
    # records: the team returns [R, episodes] and each agent's [R, episodes, N], float32, allocated up front
    records = R * cfg.episodes * 4 * (1 + N)
    # worlds: rel, squares, distances ... float64 [., entities, N, W]; the greedy evaluation's R worlds too
    obstacles = max((p.n_obstacles for p in cfg.resolved_phases), default=0)
    world = 8 * 8 * entities * N * (W + (R if cfg.greedy_eval_episodes else 0))
    # networks: actor + C critics per (run, group); x7 = parameters, grads, 2 Adam moments, target, APSN, spare
    h, layers = L.hidden, L.n_layers
    critic_in = (N * (od + ad)) if L.critic == "central" else (od + ad)

    def mlp(i: int, o: int) -> int:
        return i * h + h + (layers - 1) * (h * h + h) + h * o + o

    params = R * groups * (mlp(od, ad) + L.n_critics * mlp(critic_in, N if groups == 1 else 1))
    # one update: the gathered batch [R, N, B, N, 2*od + ad] and C critics' activations [C, R, N, B, h] x layers x 3
    B = L.batch_size
    return {
        "the replay buffers": (filled * R * (row + trees), f"{fill}, runs={R}{agents}"),
        "the return records": (records, f"runs={R}, episodes={cfg.episodes}{agents}"),
        "the worlds": (world, f"runs={R}, envs_per_run={E}{agents}, phases[].n_obstacles={obstacles}"),
        "the networks": (7 * 4 * params, f"learner.hidden={h}, learner.n_layers={layers}, runs={R}{agents}"),
        "one update's batch": (
            4 * R * N * B * N * (2 * od + ad) + 4 * L.n_critics * R * N * B * h * layers * 3,
            f"learner.batch_size={B}, learner.hidden={h}, runs={R}{agents}",
        ),
    }


def estimate_bytes(cfg: TrainConfig, spec: EnvSpec | None = None) -> int:
    """Bytes the training of ``cfg`` will hold at its peak (the sum of :func:`memory_terms`)."""
    return int(sum(b for b, _ in memory_terms(cfg, spec).values()))


def _gb(n: float) -> str:
    gib = int(n) >> 30
    if gib < 2**50:
        return f"{n / 2**30:,.1f} GiB"
    return f"{float(gib):.2e} GiB" if gib.bit_length() < 1000 else f"about 2^{gib.bit_length()} GiB"


def check_memory(cfg: TrainConfig, spec: EnvSpec | None = None) -> int:
    """Refuse (``ConfigError``) a configuration whose estimate exceeds the available memory, naming the part
    that needs most and the fields that size it; returns the estimate. ``spec``: the sizes of a third-party
    env (``cfg.env``), whose sizes the config does not say."""
    reserve, limit = replay_reserve_bytes(cfg, spec), total_bytes()
    if limit is not None and reserve > limit:
        N, od, ad, _ = _sizes(cfg, spec)
        who = f"{N} agents" if cfg.env is not None else f"n_agents={N} agents"
        raise ConfigError(
            f"learner.replay.capacity={cfg.learner.replay.capacity} transitions of {who} "
            f"({2 * od + ad + 2} floats each) with runs={cfg.runs} reserve about {_gb(reserve)} for the replay "
            f"buffers; this machine has {_gb(limit)} of memory and swap in all"
        )
    terms = memory_terms(cfg, spec)
    need = int(sum(b for b, _ in terms.values()))
    have = available_bytes()
    if have is not None and need > have:
        part, (most, fields) = max(terms.items(), key=lambda kv: kv[1][0])
        raise ConfigError(
            f"this configuration needs about {_gb(need)} of memory, {_gb(most)} of it for {part} ({fields}); "
            f"this machine has {_gb(have)} available"
        )
    return need


def logical_cores() -> int:
    """The machine's logical cores (``os.cpu_count()``; 1 when it cannot tell)."""
    return os.cpu_count() or 1


def check_threads(cfg: TrainConfig) -> None:
    """Refuse (``ConfigError``) more torch threads than the machine has logical cores: ``threads`` and
    ``learner.update_threads`` (thousands of OS threads crash torch or drown the machine)."""
    cores = logical_cores()
    for name, value in (("threads", cfg.threads), ("learner.update_threads", cfg.learner.update_threads)):
        if value > cores:
            raise ConfigError(f"{name}={value} exceeds this machine's {cores} logical cores; use at most {cores}")
