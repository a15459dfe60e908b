"""How much memory a training needs, estimated before anything is allocated.

A configuration that cannot fit (``--episodes 1e11``, ``--runs 1e8``, ``replay.capacity=1e12``,
``n_agents=1e5``, ``hidden=1e7``) is refused with the estimate and the machine's available memory,
before the run directory is created. The estimate counts what grows with the configuration: the replay
rings and sum-trees as far as training fills them (they are lazily mapped), the return record, the
batched worlds' geometry, the networks with their gradients, Adam moments, targets and APSN copy, and
the largest tensors of one update. It is an estimate (within a factor of about 2 of the resident size),
which is all a refusal needs.
"""

from __future__ import annotations

import os

from macph.configs import ConfigError
from macph.envs.scenarios import Communication, Navigation
from macph.spec import EnvSpec
from macph.training.config import TrainConfig

__all__ = ["available_bytes", "check_memory", "estimate_bytes", "replay_reserve_bytes", "total_bytes"]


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


def estimate_bytes(cfg: TrainConfig, spec: EnvSpec | None = None) -> int:
    """Bytes the training of ``cfg`` will hold at its peak (see the module docstring); ``spec``: the
    sizes of a third-party env (``cfg.env``)."""
    N, od, ad, entities = _sizes(cfg, spec)
    R, E, L = cfg.runs, cfg.envs_per_run, cfg.learner
    W = R * E
    # replay: the ring fills as far as training writes it; float32 rows, float64 trees (2 nodes a leaf)
    filled = min(L.replay.capacity, cfg.episodes * cfg.episode_length * E)
    row = N * (2 * od + ad + 2) * 4
    groups = L.agent_groups(N)
    trees = 2 * 8 * groups if L.replay.kind != "uniform" else 0
    replay = filled * R * (row + trees)
    returns = R * cfg.episodes * 4
    world = 8 * 8 * entities * N * W  # rel, squares, distances ... float64 [., entities, N, W]
    # networks: actor + C critics per (run, group); ×7 = parameters, grads, 2 Adam moments, target, APSN, spare
    h, layers = L.hidden, L.n_layers
    critic_in = (N * (od + ad)) if L.critic == "central" else (od + ad)

    def mlp(i: int, o: int) -> int:
        return i * h + h + (layers - 1) * (h * h + h) + h * o + o

    params = R * groups * (mlp(od, ad) + L.n_critics * mlp(critic_in, N if groups == 1 else 1))
    nets = 7 * 4 * params
    # one update: the gathered batch [R, N, B, N, 2*od + ad] and C critics' activations [C, R, N, B, h] x layers x 3
    B = L.batch_size
    batch = 4 * R * N * B * N * (2 * od + ad)
    acts = 4 * L.n_critics * R * N * B * h * layers * 3
    return int(replay + returns + world + nets + batch + acts)


def _gb(n: float) -> str:
    return f"{n / 2**30:,.1f} GiB" if n < 2**50 else f"{n / 2**30:.2e} GiB"


def check_memory(cfg: TrainConfig, spec: EnvSpec | None = None) -> int:
    """Refuse (``ConfigError``) a configuration whose estimate exceeds the available memory; returns the
    estimate. ``spec``: the sizes of a third-party env (``cfg.env``), whose sizes the config does not say."""
    reserve, limit = replay_reserve_bytes(cfg, spec), total_bytes()
    if limit is not None and reserve > limit:
        raise ConfigError(
            f"learner.replay.capacity={cfg.learner.replay.capacity} with runs={cfg.runs} reserves about "
            f"{_gb(reserve)} for the replay buffers; this machine has {_gb(limit)} of memory and swap in all"
        )
    need = estimate_bytes(cfg, spec)
    have = available_bytes()
    if have is not None and need > have:
        raise ConfigError(
            f"this configuration needs about {_gb(need)} of memory (runs={cfg.runs}, episodes={cfg.episodes}, "
            f"learner.replay.capacity={cfg.learner.replay.capacity}, n_agents={cfg.n_agents}, "
            f"learner.hidden={cfg.learner.hidden}); this machine has {_gb(have)} available"
        )
    return need
