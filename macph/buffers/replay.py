"""Replay buffers batched over runs: uniform (MADDPG), prioritised (PER) and composite (CERB).

Storage
    One FIFO ring per run holds the *joint* transition of all N agents, stored once: MADDPG keeps one
    buffer per agent, but those grow in lockstep and are always indexed with the same index list, so
    one joint ring is equivalent. The ring is a single float32 array ``[capacity, R, F]`` (slot-major,
    so the filled part ``[:len]`` is one contiguous block that ``state_dict`` can hand out without a
    copy) whose F = N * (2 * obs_dim + act_dim + 2) columns are, in order::

        obs [N * obs_dim] | act [N * act_dim] | next_obs [N * obs_dim] | rew [N] | done [N]

    It is allocated with ``np.zeros`` (fresh, lazily mapped zero pages: untouched capacity costs no
    memory; ``torch.zeros`` would write every page up front) and shared with a torch view.

Sampling
    Every (run r, learning agent i) pair draws its own B slots (MADDPG: each agent's update draws
    its own ``make_index``), then the joint obs/act/next_obs of all agents and the learning agent's
    rew/done are gathered at those slots. Prioritised and composite buffers keep one sum-tree per
    (run, agent) pair, T = R * N trees in row ``r * N + i``, because each agent learns from its own
    TD errors and so has its own priorities.

Run independence
    Each buffer owns one numpy ``Generator`` (PCG64), seeded from ``SeedSequence(seed,
    spawn_key=(0x5245504C,))`` so that the stream differs from anything else seeded with the same
    integer. Every ``sample`` call draws a block of uniforms whose shape depends only on (R, N, B),
    never on the data: ``[R, N, B]`` for uniform, ``[R * N, B]`` (or ``[R * N, B - recent]``) for
    the sum-trees. Run r always receives the same rows of that block, and turns them into slots
    using only its own size and its own trees. So run r's batches are a function of (seed, R, N, the
    sequence of batch sizes, run r's own data and priorities): changing another run's data or
    priorities leaves them unchanged, bit for bit. Across runs the draws are disjoint parts of one
    PCG64 stream, i.e. statistically independent.

Shared batches (``groups = 1``)
    When all agents of a run share one set of networks (``LearnerConfig.share_params``), a run draws
    one set of B slots (one sum-tree per run, T = R) and every learning agent's batch is that same
    set: ``obs``/``act``/``next_obs`` and ``weights``/``indices`` are broadcast views along the
    learning-agent axis (no copies), ``rew``/``done`` still hold each agent's own values. A slot's
    new priority is the max of the agents' |δ| (as the max over twin critics).

Forgetting
    ``forget(runs)`` empties the replay of some runs (a change point in their environment) without
    touching the others: each selected run stops sampling every transition stored so far, as if its
    ring had been emptied now, while the shared pointer, ``len`` and the storage stay as they are. A
    run keeps ``_forgot_at[r]``, the number of adds made when it last forgot, and can sample its
    ``stored()[r] = min(len, adds since then)`` newest slots. Uniform draws map the same uniforms onto
    those slots; the sum-trees of a forgetting run are zeroed (the new entries start again from the
    initial running max 1) and its IS weights use n = its own count. A run with nothing (or, with
    staging, no D part) to sample from still gets a batch, any slots with weights 1, so ``sample``
    never fails for it: the caller discards that run's update (``stored()`` says which). Runs that
    never forgot sample bit for bit as before, and while no run has a forgotten slot left the code
    path is the one without forgetting.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import Any

import numpy as np
import torch

from .batch import Batch
from .config import ReplayConfig
from .sumtree import SumTree

__all__ = [
    "ReplayBuffer",
    "UniformReplay",
    "PrioritisedReplay",
    "CompositeReplay",
    "make_buffer",
]

ArrayLike = np.ndarray | torch.Tensor

_STREAM_KEY = 0x5245504C  # "REPL": keys the replay RNG stream apart from others using the same seed


def _to_numpy(x: Any) -> np.ndarray:
    """A numpy view/copy of ``x`` (numpy, torch on any device, or nested lists)."""
    if isinstance(x, torch.Tensor):
        return x.detach().cpu().numpy()
    return np.asarray(x)


class ReplayBuffer(ABC):
    """The contract every replay buffer meets (``docs/CONTRACTS.md``, buffers -> learner).

    Args:
        cfg: the replay settings (validated by ``ReplayConfig`` itself; ``cfg.kind`` must be this class's
            ``kind``): capacity, transitions kept per run (FIFO ring), and the PER / CERB constants.
        num_runs: R, independent runs stored side by side.
        n_agents: N agents per run.
        obs_dim: observation size per agent.
        act_dim: action size per agent.
        seed: seeds this buffer's sampling generator (see the module docstring).
        groups: sampling groups per run: ``n_agents`` (the default: every agent draws its own batch)
            or 1 (one batch per run shared by all agents; see the module docstring).
    """

    kind: str = ""

    def __init__(
        self,
        cfg: ReplayConfig,
        num_runs: int,
        n_agents: int,
        obs_dim: int,
        act_dim: int,
        seed: int,
        groups: int | None = None,
    ) -> None:
        if not isinstance(cfg, ReplayConfig):
            raise TypeError(f"{type(self).__name__} takes a ReplayConfig first, got {cfg!r}")
        if cfg.kind != self.kind:
            raise ValueError(
                f"{type(self).__name__} needs replay.kind={self.kind!r}, got {cfg.kind!r} (see make_buffer)"
            )
        self.cfg = cfg
        for name, value in (
            ("num_runs", num_runs),
            ("n_agents", n_agents),
            ("obs_dim", obs_dim),
            ("act_dim", act_dim),
        ):
            if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value <= 0:
                raise ValueError(f"{name} must be a positive int, got {value!r}")
        if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
            raise ValueError(f"seed must be a non-negative int, got {seed!r}")
        self.num_runs, self.n_agents = int(num_runs), int(n_agents)
        groups = self.n_agents if groups is None else groups
        if isinstance(groups, bool) or not isinstance(groups, (int, np.integer)) or groups not in (1, self.n_agents):
            raise ValueError(f"groups must be 1 or n_agents ({self.n_agents}), got {groups!r}")
        self.groups = int(groups)
        self.obs_dim, self.act_dim = int(obs_dim), int(act_dim)
        self.capacity = int(cfg.capacity)
        self.seed = int(seed)

        R, N, od, ad = self.num_runs, self.n_agents, self.obs_dim, self.act_dim
        # Column layout of one stored joint transition (see the module docstring).
        o0 = 0
        a0 = o0 + N * od
        n0 = a0 + N * ad
        r0 = n0 + N * od
        d0 = r0 + N
        self.row_width = d0 + N
        self._cols = {
            "obs": (slice(o0, a0), (R, N, od)),
            "act": (slice(a0, n0), (R, N, ad)),
            "next_obs": (slice(n0, r0), (R, N, od)),
            "rew": (slice(r0, d0), (R, N)),
            "done": (slice(d0, self.row_width), (R, N)),
        }
        self._np = np.zeros((self.capacity, R, self.row_width), dtype=np.float32)
        self._data = torch.from_numpy(self._np)  # shares memory with self._np
        self._ptr = 0  # next slot to write (the same in every run: runs add in lockstep)
        self._size = 0
        self._added = 0  # transitions ever added per run (the same in every run)
        # per run: _added when the run last forgot (0 = never); see the module docstring, "Forgetting"
        self._forgot_at = np.zeros(R, dtype=np.int64)
        self._forgetting = False  # some run may still hold forgotten slots (else: the plain code path)
        self._rng = np.random.Generator(np.random.PCG64(np.random.SeedSequence(self.seed, spawn_key=(_STREAM_KEY,))))

    # ------------------------------------------------------------------ size and memory
    def __len__(self) -> int:
        """Transitions stored per run (the same for every run)."""
        return self._size

    @property
    def bytes_per_transition(self) -> int:
        """Bytes of storage per stored joint transition of one run (all agents), trees included."""
        return self.row_width * 4 + self._tree_bytes_per_slot_per_run()

    @property
    def nbytes(self) -> int:
        """Bytes reserved by storage and trees at full capacity (pages are mapped as they fill)."""
        return self.capacity * self.num_runs * self.bytes_per_transition

    def _tree_bytes_per_slot_per_run(self) -> int:
        return 0

    # ------------------------------------------------------------------ forgetting
    def stored(self) -> np.ndarray:
        """Transitions each run can sample now, ``[R]`` int64: ``min(len, adds since the run last forgot)``
        (``len(self)`` for every run that never forgot)."""
        return np.minimum(self._size, self._added - self._forgot_at).astype(np.int64)

    def forget(self, runs: ArrayLike | list[int] | tuple[int, ...]) -> None:
        """Forget everything the selected runs have stored so far (see the module docstring, "Forgetting").

        Args:
            runs: a bool mask ``[R]`` or a sequence of run indices. Transitions added afterwards are
                sampled normally; the other runs, the pointer and ``len`` are untouched.
        """
        mask = self._run_mask(runs, "forget")
        if not mask.any():
            return
        self._forgot_at[mask] = self._added
        self._forgetting = True
        self._on_forget(mask)

    def _run_mask(self, runs: Any, what: str) -> np.ndarray:
        """``runs`` (bool ``[R]`` or run indices) as a bool mask ``[R]``."""
        a = _to_numpy(runs)
        R = self.num_runs
        if a.dtype == bool:
            if a.shape != (R,):
                raise ValueError(f"{what}: a bool runs mask must have shape [R={R}], got {list(a.shape)}")
            return a.copy()
        a = a.reshape(-1)
        if a.size and a.dtype.kind not in "iu":
            raise ValueError(f"{what}: runs must be a bool mask [R] or run indices, got dtype {a.dtype}")
        if a.size and (a.min() < 0 or a.max() >= R):
            raise ValueError(f"{what}: run indices must lie in [0, {R}), got {a.tolist()}")
        mask = np.zeros(R, dtype=bool)
        mask[a.astype(np.int64)] = True
        return mask

    def _forget_active(self) -> bool:
        """Whether some run still holds forgotten slots; clears the flag once every run's ring is valid
        again, so the plain code path returns (it gives the same results then)."""
        if self._forgetting and bool(np.all(self._added - self._forgot_at >= self._size)):
            self._forgetting = False
        return self._forgetting

    def _on_forget(self, mask: np.ndarray) -> None:  # noqa: B027 - a hook, a no-op by default
        """Hook: kind-specific bookkeeping after the runs ``mask [R]`` forgot."""

    def stats(self) -> dict[str, float]:
        """Scalars worth logging about the buffer's state (none for uniform replay)."""
        return {}

    # ------------------------------------------------------------------ writing
    def add(
        self,
        obs: ArrayLike,
        act: ArrayLike,
        rew: ArrayLike,
        next_obs: ArrayLike,
        done: ArrayLike,
    ) -> None:
        """Store one joint transition per run, overwriting the oldest when full.

        Args:
            obs: ``[R, N, obs_dim]``; act: ``[R, N, act_dim]``; rew: ``[R, N]``;
            next_obs: ``[R, N, obs_dim]``; done: ``[R, N]`` (bool or float). numpy or torch.
        """
        slot = self._ptr
        row = self._np[slot]  # [R, F] view into the ring
        for name, x in (("obs", obs), ("act", act), ("rew", rew), ("next_obs", next_obs), ("done", done)):
            cols, shape = self._cols[name]
            a = _to_numpy(x)
            if a.shape != shape:
                raise ValueError(f"add: {name} must have shape {list(shape)}, got {list(a.shape)}")
            row[:, cols] = a.reshape(self.num_runs, -1)
        self._ptr = (slot + 1) % self.capacity
        self._size = min(self._size + 1, self.capacity)
        self._added += 1
        self._on_add()

    def _on_add(self) -> None:  # noqa: B027 - a hook, a no-op by default
        """Hook for priority bookkeeping after a slot was written."""

    # ------------------------------------------------------------------ sampling
    def sample(self, batch_size: int, beta: float) -> Batch:
        """One minibatch of ``batch_size`` transitions per (run, learning agent) pair.

        Args:
            batch_size: B, transitions per (run, agent).
            beta: importance-sampling exponent in [0, 1] (ignored by uniform replay).

        Returns:
            A ``Batch`` (shapes in ``batch.py``); weights are ones for uniform replay. A run that forgot
            draws only from its ``stored()`` newest transitions; one with none (or too few for its kind,
            e.g. an empty D part with staging) gets any slots with finite weights (1): discard its update.

        Raises:
            ValueError: if fewer than ``batch_size`` transitions are stored (``len``, whatever the runs
                forgot), or for a bad argument.
        """
        if isinstance(batch_size, bool) or not isinstance(batch_size, (int, np.integer)) or batch_size <= 0:
            raise ValueError(f"batch_size must be a positive int, got {batch_size!r}")
        if not 0.0 <= beta <= 1.0:
            raise ValueError(f"beta must be in [0, 1], got {beta}")
        if self._size < batch_size:
            raise ValueError(
                f"cannot sample a batch of {batch_size}: the buffer holds {self._size} transitions "
                f"per run; wait until len(buffer) >= batch_size"
            )
        self._check_batch_size(int(batch_size))
        indices, weights = self._draw(int(batch_size), float(beta))
        return self._gather(indices, weights)

    def _check_batch_size(self, batch_size: int) -> None:  # noqa: B027 - a hook, a no-op by default
        """Kind-specific batch-size checks."""

    @abstractmethod
    def _draw(self, batch_size: int, beta: float) -> tuple[np.ndarray, np.ndarray]:
        """Slots ``[R, L, B]`` int64 and IS weights ``[R, L, B]`` float for one batch (L = ``groups``)."""

    def _gather(self, indices: np.ndarray, weights: np.ndarray) -> Batch:
        """Gather the joint transitions at ``indices [R, L, B]`` into a ``Batch`` (``[R, N, B, ...]``)."""
        R, L, B = indices.shape
        N = self.n_agents
        F = self.row_width
        # Row (slot s, run r) of the [capacity * R, F] view is s * R + r.
        rows = (indices * R + np.arange(R, dtype=np.int64)[:, None, None]).reshape(-1)
        rows_t = torch.from_numpy(rows)
        table = self._data.view(self.capacity * R, F)

        def joint(name: str, *feat: int) -> torch.Tensor:
            # index_select from the column block (a strided view) writes a contiguous result
            # directly: cheaper than gathering whole rows and copying the blocks out again.
            x = table[:, self._cols[name][0]].index_select(0, rows_t).view(R, L, B, N, *feat)
            return x if L == N else x.expand(R, N, B, N, *feat)  # shared batch: a broadcast view

        def own(name: str) -> torch.Tensor:
            # The learning agent's own scalar: element (row, column start + i) of the flat storage.
            col = self._cols[name][0].start + np.arange(N, dtype=np.int64)[None, :, None]
            return (
                self._data.view(-1).take(torch.from_numpy((rows.reshape(R, L, B) * F + col).reshape(-1))).view(R, N, B)
            )

        def spread(x: np.ndarray, dtype: type) -> torch.Tensor:
            t = torch.from_numpy(np.ascontiguousarray(x, dtype=dtype))
            return t if L == N else t.expand(R, N, B)

        return Batch(
            obs=joint("obs", self.obs_dim),
            act=joint("act", self.act_dim),
            rew=own("rew"),
            next_obs=joint("next_obs", self.obs_dim),
            done=own("done"),
            weights=spread(weights, np.float32),
            indices=spread(indices, np.int64),
        )

    # ------------------------------------------------------------------ priorities
    def update_priorities(  # noqa: B027 - uniform: no-op
        self, indices: ArrayLike, td_abs: ArrayLike, runs: ArrayLike | None = None
    ) -> None:
        """Set new priorities from absolute TD errors (``[R, N, B]`` each; no-op for uniform). ``runs``: an
        optional bool mask ``[R]``; only those runs' priorities change."""

    # ------------------------------------------------------------------ checkpoints
    def state_dict(self) -> dict[str, Any]:
        """Everything needed to continue exactly: filled storage, pointer, size, RNG (and trees).

        ``data`` is the filled part ``[len, R, F]`` and shares memory with the buffer (as
        ``nn.Module.state_dict`` shares parameters): save it before adding more. All values are
        tensors or plain Python objects, so ``torch.load(..., weights_only=True)`` reads it.
        """
        return {
            "kind": self.kind,
            "num_runs": self.num_runs,
            "n_agents": self.n_agents,
            "obs_dim": self.obs_dim,
            "act_dim": self.act_dim,
            "capacity": self.capacity,
            "groups": self.groups,
            "ptr": self._ptr,
            "size": self._size,
            # A tensor over exactly the filled prefix (not a view of the whole ring), so torch.save
            # writes only the filled part.
            "data": torch.from_numpy(self._np[: self._size]),
            "rng": self._rng.bit_generator.state,
            "added": self._added,
            "forgot_at": torch.from_numpy(self._forgot_at.copy()),
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore from ``state_dict()``; the buffer must have been built with the same shapes."""
        for key in ("kind", "num_runs", "n_agents", "obs_dim", "act_dim", "capacity"):
            if state.get(key) != getattr(self, key):
                raise ValueError(
                    f"load_state_dict: {key} mismatch: checkpoint has {state.get(key)!r}, "
                    f"this buffer has {getattr(self, key)!r}"
                )
        if state.get("groups", self.n_agents) != self.groups:  # checkpoints before groups existed: n_agents
            raise ValueError(
                f"load_state_dict: groups mismatch: checkpoint has {state.get('groups', self.n_agents)!r} sampling "
                f"group(s) per run, this buffer has {self.groups!r} (share_params differs?)"
            )
        size, ptr = int(state["size"]), int(state["ptr"])
        data = _to_numpy(state["data"])
        if data.shape != (size, self.num_runs, self.row_width):
            raise ValueError(
                f"load_state_dict: data must be [{size}, {self.num_runs}, {self.row_width}], got {list(data.shape)}"
            )
        if not (0 <= size <= self.capacity and 0 <= ptr < self.capacity):
            raise ValueError(f"load_state_dict: bad size/ptr {size}/{ptr} for capacity {self.capacity}")
        added = int(state.get("added", size))  # older checkpoints: as if never wrapped (only forget reads it)
        forgot_at = np.zeros(self.num_runs, dtype=np.int64)
        if "forgot_at" in state:  # older checkpoints: no run ever forgot
            forgot_at = _to_numpy(state["forgot_at"]).astype(np.int64).reshape(-1).copy()
        if added < size or forgot_at.shape != (self.num_runs,) or np.any(forgot_at < 0) or np.any(forgot_at > added):
            raise ValueError(
                f"load_state_dict: bad added/forgot_at {added}/{forgot_at.tolist()} for size {size} and "
                f"{self.num_runs} runs"
            )
        if size and data.ctypes.data != self._np.ctypes.data:  # skip a state_dict of this very buffer
            self._np[:size] = data  # numpy handles any other overlap
        # Clear only what this buffer had filled beyond the restored part; never-filled slots are
        # still untouched zero pages.
        self._np[size : max(size, self._size)] = 0.0
        self._size, self._ptr = size, ptr
        self._rng.bit_generator.state = state["rng"]
        self._added, self._forgot_at = added, forgot_at
        self._forgetting = bool(np.any(added - forgot_at < size))


class UniformReplay(ReplayBuffer):
    """MADDPG's replay: every (run, agent) draws B slots uniformly, with replacement, from the
    filled part of its run's ring (``make_index``). Weights are ones. A run that forgot maps the same
    uniforms onto its ``stored()`` newest slots (its newest slot when it has none)."""

    kind = "uniform"

    def _draw(self, batch_size: int, beta: float) -> tuple[np.ndarray, np.ndarray]:
        shape = (self.num_runs, self.groups, batch_size)
        # floor(u * len) rather than rng.integers: a fixed number of draws per call, so run r's
        # uniforms never depend on anything but the call sequence (see the module docstring).
        u = self._rng.random(shape)
        idx = np.minimum((u * self._size).astype(np.int64), self._size - 1)
        if self._forget_active():
            n = self.stored()
            part = n < self._size  # runs holding forgotten slots
            nr = np.maximum(n[part], 1)[:, None, None]  # none stored: the newest slot
            age = np.minimum((u[part] * nr).astype(np.int64), nr - 1)  # 0 = the oldest valid, nr - 1 = the newest
            idx[part] = (self._ptr - nr + age) % self.capacity
        return idx, np.ones(shape, dtype=np.float32)

    def sample_recent(self, batch_size: int, window: int) -> Batch:
        """A minibatch whose every (run, group) draws ``batch_size`` slots uniformly, with replacement, from the
        ``window`` newest transitions of its run (all stored ones when fewer are stored): ERE's draw (Wang &
        Ross 2019; ``LearnerConfig.ere`` computes the window). The same number of uniforms as :meth:`sample`
        (``[R, L, B]``, mapped by ``floor(u·c)`` onto the c = min(window, len) newest slots), so run r's batch
        depends only on its own data and the call sequence; weights are ones. A run that forgot takes
        c = min(window, ``stored()[r]``) (its newest slot when that is 0).

        Raises:
            ValueError: for a bad argument, or if fewer than ``batch_size`` transitions are stored.
        """
        if isinstance(window, bool) or not isinstance(window, (int, np.integer)) or window <= 0:
            raise ValueError(f"window must be a positive int, got {window!r}")
        if isinstance(batch_size, bool) or not isinstance(batch_size, (int, np.integer)) or batch_size <= 0:
            raise ValueError(f"batch_size must be a positive int, got {batch_size!r}")
        if self._size < batch_size:
            raise ValueError(
                f"cannot sample a batch of {batch_size}: the buffer holds {self._size} transitions "
                f"per run; wait until len(buffer) >= batch_size"
            )
        c: int | np.ndarray = min(int(window), self._size)
        shape = (self.num_runs, self.groups, int(batch_size))
        u = self._rng.random(shape)
        if self._forget_active():  # per run: c_r = min(window, stored), at least 1 (the newest slot)
            c = np.maximum(np.minimum(int(window), self.stored()), 1)[:, None, None]
        age = np.minimum((u * c).astype(np.int64), c - 1)  # 0 = the oldest of the window, c - 1 = the newest
        idx = (self._ptr - c + age) % self.capacity
        return self._gather(idx, np.ones(shape, dtype=np.float32))


class PrioritisedReplay(ReplayBuffer):
    """Proportional prioritised replay (Schaul et al. 2016), one sum-tree per (run, agent group).

    Sampling is stratified (baselines): P(i) = p_i^alpha / sum_k p_k^alpha; IS weights
    w = (len * P)^-beta, normalised by the largest weight in that (run, agent)'s batch
    (``weight_norm='buffer'``: by the largest possible one, (len * P_min)^-beta, as baselines). A new
    transition's leaf is ``max_p^alpha``, ``max_p`` being the largest priority that tree has seen
    (before the exponent, starting at 1.0). Priorities of new transitions are written lazily, at the
    next ``sample``/``update_priorities``/``state_dict``, in one vectorised tree update: appending
    costs no tree work per environment step, and the result is the same because ``max_p`` only
    changes inside ``update_priorities``, which flushes first.

    ``forget`` zeroes the selected runs' trees (a zero leaf is never drawn; a draw that float rounding
    lands on one is moved onto the run's newest valid slot) and resets their running max to 1, so the
    post-forget transitions are sampled as in a fresh buffer holding only them: their IS weights use
    n = ``stored()[r]`` and ``weight_norm='buffer'`` takes the smallest positive leaf.

    Reads ``cfg.alpha`` (priority exponent), ``cfg.eps`` (added to |TD error|), ``cfg.weight_norm``,
    ``cfg.priority_clip`` and ``cfg.new_priority``; arguments as ``ReplayBuffer``.
    """

    kind = "prioritised"

    def __init__(
        self,
        cfg: ReplayConfig,
        num_runs: int,
        n_agents: int,
        obs_dim: int,
        act_dim: int,
        seed: int,
        groups: int | None = None,
    ) -> None:
        super().__init__(cfg, num_runs, n_agents, obs_dim, act_dim, seed, groups)
        self.weight_norm = cfg.weight_norm
        self.priority_clip = float(cfg.priority_clip)
        self.new_priority = cfg.new_priority
        self.alpha, self.eps = float(cfg.alpha), float(cfg.eps)
        self.num_trees = self.num_runs * self.groups
        self.tree = SumTree(self.num_trees, self.capacity)
        """The T = R * L sum-trees (row r * L + i), leaves p^alpha. Read it after ``flush()``."""
        self._max_p = np.ones(self.num_trees, dtype=np.float64)
        self._pending = 0  # slots added since the last flush (the newest ones before _ptr)

    def _tree_bytes_per_slot_per_run(self) -> int:
        # float64 [T, 2 * n_leaves]: per slot of one run, L trees * 2 nodes * 8 bytes * rounding.
        return round(self.groups * 2 * 8 * self.tree.n_leaves / self.capacity)

    @property
    def max_priority(self) -> np.ndarray:
        """Running max priority (before alpha) per (run, agent group), ``[R, L]`` (a copy)."""
        return self._max_p.reshape(self.num_runs, self.groups).copy()

    def _on_add(self) -> None:
        self._pending += 1

    def _on_forget(self, mask: np.ndarray) -> None:
        self.flush()  # the pending (pre-forget) entries first, so that nothing of them survives the clear
        trees = np.repeat(mask, self.groups)
        self.tree.clear(trees)
        self._max_p[trees] = 1.0  # a fresh buffer's initial running max

    _d_offset = 0
    """How many of the newest slots are outside the sampled main part D (staged composite: ``recent``)."""

    def _tree_stored(self) -> np.ndarray:
        """``stored()`` per tree, ``[T]``."""
        return np.repeat(self.stored(), self.groups)

    def _tree_mask(self, runs: Any) -> np.ndarray | None:
        """An ``update_priorities`` runs mask as a tree mask ``[T]`` (None: every tree)."""
        return None if runs is None else np.repeat(self._run_mask(runs, "update_priorities"), self.groups)

    def _valid_main(self, idx: np.ndarray) -> np.ndarray:
        """``[T, K]``: whether slot ``idx[t, k]`` may take a priority in tree t. Trees of runs holding
        forgotten slots accept only their post-forget D slots; every other tree accepts every slot."""
        stored = self._tree_stored()[:, None]
        age = (self._ptr - 1 - idx) % self.capacity  # 0 = the newest transition
        return (stored >= self._size) | ((age < stored) & (age >= self._d_offset))

    def stats(self) -> dict[str, float]:
        """``mean_leaf_priority`` (leaves hold p^alpha, averaged over slots and trees) and ``max_priority``
        (the running max of p itself, over trees)."""
        if not len(self):
            return {}
        self.flush()
        return {
            "mean_leaf_priority": float(np.mean(self.tree.total()) / len(self)),
            "max_priority": float(np.max(self._max_p)),
        }

    def flush(self) -> None:
        """Write max-priority leaves for the transitions added since the last flush."""
        n = min(self._pending, self.capacity)
        if n == 0:
            return
        slots = (self._ptr - n + np.arange(n, dtype=np.int64)) % self.capacity
        self.tree.update_columns(slots, self._new_leaf()[:, None])
        self._pending = 0

    def _new_leaf(self) -> np.ndarray:
        """Leaf ``p^alpha`` ``[T]`` of a transition entering the trees (``new_priority``, read here only)."""
        if self.new_priority == "running_max":
            return self._max_p**self.alpha
        n = min(self._pending, self.capacity)
        surviving = self._size - n  # slots written before and not overwritten by the pending adds
        if surviving <= 0:
            return self._max_p**self.alpha  # nothing stored yet: the initial priority, 1
        # they are the slots (ptr - size + j) % capacity, j < surviving (before or after the ring wraps)
        best = self.tree.max_range(self._ptr - self._size, surviving)  # the largest p^alpha stored now
        return np.where(best > 0, best, self._max_p**self.alpha)

    def _priority(self, td_abs: np.ndarray) -> np.ndarray:
        """``p = |td| (clipped at priority_clip when > 0) + eps`` (float64)."""
        td = np.abs(td_abs)
        if self.priority_clip > 0:
            td = np.minimum(td, self.priority_clip)
        return td + self.eps

    def _sample_raw(
        self, k: int, beta: float, n_main: int | None = None, counts: np.ndarray | None = None
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """k stratified slots per tree ``[T, k]``, their raw IS weights ``(n·P)^-beta`` ``[T, k]`` and the
        normaliser ``[T, 1]`` that ``weight_norm`` names (n = ``n_main``, default ``len``). ``counts``
        ``[T]``: tree t draws only ``counts[t]`` samples (``SumTree.stratified_sample``); its other
        columns repeat its first, so they leave the batch maximum unchanged."""
        self.flush()
        n = self._size if n_main is None else n_main
        slots = self._main_slots(self.tree.stratified_sample(k, self._rng, self._size, counts))
        if self._forget_active():
            return self._sample_raw_forgetting(slots, beta, n)
        prob = self.tree.get(slots) / self.tree.total()[:, None]
        w = (n * prob) ** (-beta)
        if self.weight_norm == "batch":
            norm = w.max(axis=1, keepdims=True)  # the paper's normalisation: by this batch's max weight
        else:  # baselines: by the largest possible weight, from the smallest priority stored
            p_min = self.tree.min(positive=self._zero_leaves) / self.tree.total()
            norm = ((n * p_min) ** (-beta))[:, None]
        return slots, w, norm

    def _sample_raw_forgetting(
        self, slots: np.ndarray, beta: float, n: int
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``_sample_raw``'s tail while some run holds forgotten slots: tree t's n is its own |D|
        (``stored`` less the ``_d_offset`` newest), a draw on a zero leaf of such a run moves onto its
        newest D slot, and a tree with |D| = 0 gets its newest slot with raw weight and normaliser 1.
        Trees of runs holding no forgotten slot compute exactly what the plain path computes."""
        off = self._size - n  # the newest slots outside D
        stored = self._tree_stored()
        n_t = np.maximum(stored - off, 0)[:, None]  # [T, 1]
        part = (stored < self._size)[:, None]  # trees of runs holding forgotten slots
        empty = n_t == 0
        if part.any():
            fix = part & (self.tree.get(slots) == 0)  # rounding (or the clamp) landed on a forgotten slot
            to = np.where(empty, self._ptr - 1, self._ptr - 1 - off) % self.capacity  # [T, 1]
            slots = np.where(fix | empty, to, slots)
        total = self.tree.total()[:, None]
        total = np.where(empty, 1.0, total)
        prob = np.where(empty, 1.0, self.tree.get(slots) / total)
        n_w = np.maximum(n_t, 1)
        w = (n_w * prob) ** (-beta)
        if self.weight_norm == "batch":
            norm = w.max(axis=1, keepdims=True)
        else:  # the smallest positive leaf: zero leaves (forgotten, staged) are not part of the distribution
            p_min = self.tree.min(positive=True)[:, None] / total
            norm = np.where(empty, 1.0, (n_w * p_min) ** (-beta))
        return slots, w, norm

    _zero_leaves = False
    """Whether stored slots may hold leaf 0 (staged composite replay): not part of the distribution."""

    def _main_slots(self, slots: np.ndarray) -> np.ndarray:
        """Hook: the drawn slots ``[T, k]``, corrected where a draw may not land (staging)."""
        return slots

    def _sample_prioritised(self, k: int, beta: float) -> tuple[np.ndarray, np.ndarray]:
        """k stratified slots per tree and their normalised IS weights, both ``[T, k]``."""
        slots, w, norm = self._sample_raw(k, beta)
        w /= norm
        return slots, w

    def _draw(self, batch_size: int, beta: float) -> tuple[np.ndarray, np.ndarray]:
        slots, w = self._sample_prioritised(batch_size, beta)
        shape = (self.num_runs, self.groups, batch_size)
        return slots.reshape(shape), w.reshape(shape)

    def update_priorities(self, indices: ArrayLike, td_abs: ArrayLike, runs: ArrayLike | None = None) -> None:
        """p = |td| + eps per sampled slot; leaf = p^alpha; the running max takes p.

        Args:
            indices: ``[R, N, B]`` slots (``Batch.indices``).
            td_abs: ``[R, N, B]`` absolute TD errors of those transitions (the abs is re-taken).
            runs: optional bool mask ``[R]`` (or run indices): only those runs' leaves and running max
                change; the other runs' trees stay exactly as they are. None = every run.

        A slot repeated within one (run, agent) row keeps the value of its last occurrence. With
        ``groups = 1`` the agents' batches are one shared draw, and a slot takes the max over agents.
        A slot a run has forgotten (see ``forget``) is skipped for that run.
        """
        idx, td = self._check_priority_args(indices, td_abs)
        self._apply_priorities(idx, td, self._tree_mask(runs))

    def _check_priority_args(self, indices: ArrayLike, td_abs: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
        idx = _to_numpy(indices)
        td = _to_numpy(td_abs).astype(np.float64)
        R, N = self.num_runs, self.n_agents
        if idx.ndim != 3 or idx.shape[:2] != (R, N) or td.shape != idx.shape:
            raise ValueError(
                f"update_priorities: indices and td_abs must both be [R={R}, N={N}, B], "
                f"got {list(idx.shape)} and {list(td.shape)}"
            )
        if idx.dtype.kind not in "iu":
            raise ValueError(f"update_priorities: indices must be integers, got dtype {idx.dtype}")
        if idx.size and (idx.min() < 0 or idx.max() >= self._size):
            raise ValueError(f"update_priorities: indices must lie in [0, len={self._size})")
        if not np.all(np.isfinite(td)):
            raise ValueError("update_priorities: td_abs must be finite")
        if self.groups != N:  # one shared draw per run: the agents' rows are the same slots
            if not np.array_equal(idx, np.broadcast_to(idx[:, :1], idx.shape)):
                raise ValueError(
                    "update_priorities: with groups=1 every agent's indices must be the run's one shared draw"
                )
            idx, td = idx[:, :1], np.abs(td).max(axis=1, keepdims=True)
        return idx.astype(np.int64), td

    def _apply_priorities(self, idx: np.ndarray, td: np.ndarray, trees: np.ndarray | None = None) -> None:
        """Write the priorities of ``td`` at ``idx`` (``[T, K]`` after a reshape) into the trees ``trees``
        (bool ``[T]``; None = all), skipping slots a tree's run has forgotten."""
        if idx.shape[-1] == 0:
            return
        self.flush()  # new entries first take the *old* max priority
        p = self._priority(td).reshape(self.num_trees, -1)
        idx = idx.reshape(self.num_trees, -1)
        write = None if trees is None else np.broadcast_to(trees[:, None], idx.shape)
        if self._forget_active():
            write = self._valid_main(idx) if write is None else write & self._valid_main(idx)
        if write is None:
            self.tree.update(idx, p**self.alpha)
            self._max_p = np.maximum(self._max_p, p.max(axis=1))
            return
        # a skipped entry writes its slot's current leaf back (every occurrence of a slot in a row is
        # skipped alike), which leaves that tree bit for bit as it was (sumtree's invariant)
        self.tree.update(idx, np.where(write, p**self.alpha, self.tree.get(idx)))
        self._max_p = np.maximum(self._max_p, np.where(write, p, -np.inf).max(axis=1))

    def state_dict(self) -> dict[str, Any]:
        """As ``ReplayBuffer.state_dict`` plus the trees' filled leaves and the running max."""
        self.flush()
        state = super().state_dict()
        state.update(
            alpha=self.alpha,
            eps=self.eps,
            leaves=torch.from_numpy(self.tree.leaves(self._size)),
            max_priority=torch.from_numpy(self._max_p.copy()),
        )
        return state

    def load_state_dict(self, state: dict[str, Any]) -> None:
        for key in ("alpha", "eps"):
            if state.get(key) != getattr(self, key):
                raise ValueError(
                    f"load_state_dict: {key} mismatch: checkpoint has {state.get(key)!r}, "
                    f"this buffer has {getattr(self, key)!r}"
                )
        super().load_state_dict(state)
        leaves = _to_numpy(state["leaves"]).astype(np.float64)
        if leaves.shape != (self.num_trees, self._size):
            raise ValueError(
                f"load_state_dict: leaves must be [{self.num_trees}, {self._size}], got {list(leaves.shape)}"
            )
        self.tree.set_leaves(leaves)  # rebuilds the internal nodes bit for bit
        self._max_p = _to_numpy(state["max_priority"]).astype(np.float64).reshape(self.num_trees).copy()
        self._pending = 0


class CompositeReplay(PrioritisedReplay):
    """CERB: each batch is the ``recent`` newest transitions (the transition buffer T) followed by
    ``B - recent`` prioritised draws from the main buffer D.

    T needs no storage of its own: it is the newest ``recent`` slots of the ring. Without ``staging``
    (the design) the ring is also D: every new transition is in both and gets D's new-entry priority.
    With ``staging`` T is a FIFO in front of D: a slot's leaf stays 0 (never drawn for D) while it is in
    T, and when it leaves T its leaf becomes the priority of its last TD error in a batch (each T
    transition is in every batch while it is in T), or the new-entry priority if it never was in one;
    |D| = ``len - recent``.

    The recent part of a batch is ordered oldest to newest and is the same for every (run, agent). Its
    IS weight is ``recent_weight`` (read in :meth:`_weights` only): ``joint`` = T's raw weight 1 and D's
    raw weights ``(|D|·P)^-beta`` divided together by the largest of them; ``one`` = 1 beside D's
    weights divided by D's own maximum; ``mean`` = the mean of D's normalised weights.
    ``update_priorities`` takes the whole batch; the first ``recent`` entries update only the staged
    priorities (with ``staging``) and are otherwise skipped.

    Sampling needs ``len >= batch_size > recent`` (with ``staging``, ``len - recent >= 1`` too), so
    there are always ``recent`` transitions to fill T; before that ``sample`` raises (the learner only
    starts after 25,600).

    Reads ``cfg.recent`` (|T|, one value or one per run), ``cfg.recent_weight`` and ``cfg.staging`` besides
    ``PrioritisedReplay``'s settings; arguments as ``ReplayBuffer``.
    """

    kind = "composite"

    def __init__(
        self,
        cfg: ReplayConfig,
        num_runs: int,
        n_agents: int,
        obs_dim: int,
        act_dim: int,
        seed: int,
        groups: int | None = None,
    ) -> None:
        super().__init__(cfg, num_runs, n_agents, obs_dim, act_dim, seed, groups)
        recent = cfg.recent
        ks = cfg.recent_values if isinstance(recent, (tuple, list)) else (recent,) * self.num_runs
        if len(ks) != self.num_runs:
            raise ValueError(f"replay.recent gives {len(ks)} per-run values for {self.num_runs} runs")
        self.recent = max(int(k) for k in ks)
        """|T| (the largest, when runs have their own)."""
        self._recent_arg = [int(k) for k in ks] if isinstance(recent, (tuple, list)) else int(recent)
        # per-run |T|: the recent part of tree t's batch is its first k_t entries; None = one |T| for all
        self._k_tree = np.repeat(np.asarray(ks, dtype=np.int64), self.groups) if len(set(ks)) > 1 else None  # [T]
        self.recent_weight = cfg.recent_weight
        self.staging = bool(cfg.staging)
        self._zero_leaves = self.staging
        self._d_offset = self.recent if self.staging else 0
        # (ReplayBuffer._added, the transitions ever added per run, gives the FIFO order of T with staging)
        # staging: the priority (before alpha) each transition in T will carry into D, by add order
        # modulo recent; NaN = not yet set (takes the new-entry priority on leaving T).
        self._stage_p = np.full((self.num_trees, self.recent), np.nan)

    def _on_forget(self, mask: np.ndarray) -> None:
        super()._on_forget(mask)
        # staged priorities of forgotten transitions are dropped: they leave T with leaf 0 (see flush)
        self._stage_p[np.repeat(mask, self.groups)] = np.nan

    def _check_batch_size(self, batch_size: int) -> None:
        if batch_size <= self.recent:
            raise ValueError(
                f"composite replay needs batch_size > recent (|T| = {self.recent}), got batch_size={batch_size}"
            )
        if self.staging and self._size <= self.recent:
            raise ValueError(
                f"staged composite replay needs more than recent={self.recent} transitions (D is empty), "
                f"holds {self._size}"
            )

    def flush(self) -> None:
        """Write the leaves of the transitions added since the last flush (see the class docstring)."""
        if not self.staging:
            super().flush()
            return
        n = min(self._pending, self.capacity)
        if n == 0:
            return
        k, M = self.recent, self._added
        new_leaf = self._new_leaf()  # [T], before the new slots are zeroed
        # transitions that left T during these adds: add order m in [M - n - k, M - k)
        left = np.arange(max(0, M - n - k), max(0, M - k), dtype=np.int64)
        left = left[left >= M - self.capacity]  # (slots overwritten again in this flush are gone)
        if left.size:
            staged = self._stage_p[:, left % k]  # [T, n_left]; NaN for never-staged ones
            leaves = np.where(np.isnan(staged), new_leaf[:, None], np.nan_to_num(staged) ** self.alpha)
            never = left >= M - n  # added and left within this flush: never staged
            leaves[:, never] = new_leaf[:, None]
            if self._forget_active():  # a transition its run forgot enters D with leaf 0
                fa = np.repeat(self._forgot_at, self.groups)[:, None]
                leaves = np.where(left[None, :] < fa, 0.0, leaves)
            self.tree.update_columns(left % self.capacity, leaves)
        entered = np.arange(max(M - n, M - k), M, dtype=np.int64)  # the newest, now in T
        self.tree.update_columns(entered % self.capacity, np.zeros((self.num_trees, 1)))
        self._stage_p[:, entered % k] = np.nan
        self._pending = 0

    def _main_slots(self, slots: np.ndarray) -> np.ndarray:
        """With staging, a draw that float rounding pushed onto a zero leaf (a T slot; the clamp to the
        filled range can do that) becomes D's newest slot, the one just below T."""
        if not self.staging:
            return slots
        zero = self.tree.get(slots) == 0
        if zero.any():
            slots = slots.copy()
            slots[zero] = (self._ptr - self.recent - 1) % self.capacity
        return slots

    def _draw(self, batch_size: int, beta: float) -> tuple[np.ndarray, np.ndarray]:
        if self._k_tree is not None:
            return self._draw_per_run(batch_size, beta)
        k = self.recent
        n_main = self._size - k if self.staging else self._size
        d_slots, d_raw, norm = self._sample_raw(batch_size - k, beta, n_main)
        recent = (self._ptr - k + np.arange(k, dtype=np.int64)) % self.capacity  # oldest..newest
        T = self.num_trees
        slots = np.concatenate([np.broadcast_to(recent, (T, k)), d_slots], axis=1)
        if self._forget_active():
            slots[:, :k] = self._recent_slots(np.full((T, 1), k), k)
        w = self._weights(d_raw, norm, k)
        shape = (self.num_runs, self.groups, batch_size)
        return slots.reshape(shape), w.reshape(shape)

    def _draw_per_run(self, batch_size: int, beta: float) -> tuple[np.ndarray, np.ndarray]:
        """Runs with their own |T| = k_t: tree t's batch is its k_t newest slots, then B - k_t draws
        from D (stratified into B - k_t segments). Layout ``[T, B]`` as with one |T|, boundary per row."""
        assert self._k_tree is not None
        kt = self._k_tree[:, None]  # [T, 1]
        width = batch_size - int(kt.min())  # the widest D part
        d_slots, d_raw, norm = self._sample_raw(width, beta, None, counts=batch_size - kt[:, 0])
        j = np.arange(batch_size, dtype=np.int64)[None, :]
        is_recent = j < kt  # [T, B]
        d_at = np.clip(j - kt, 0, width - 1)  # D column of batch position j
        recent = self._recent_slots(kt, batch_size) if self._forget_active() else (self._ptr - kt + j) % self.capacity
        slots = np.where(is_recent, recent, np.take_along_axis(d_slots, d_at, 1))
        w = self._weights(np.take_along_axis(d_raw, d_at, 1), norm, d_valid=~is_recent)
        shape = (self.num_runs, self.groups, batch_size)
        return slots.reshape(shape), w.reshape(shape)

    def _recent_slots(self, kt: np.ndarray, width: int) -> np.ndarray:
        """The recent part's slots ``[T, width]`` (columns j < ``kt [T, 1]``, oldest..newest) while some run
        holds forgotten slots: a run with fewer than k_t stored repeats its valid newest slots (its newest
        slot when it has none); the others get their k_t newest slots, as without forgetting."""
        age = kt - 1 - np.arange(width, dtype=np.int64)[None, :]  # 0 = the newest
        stored = np.maximum(self._tree_stored(), 1)[:, None]
        age = np.where(age >= 0, age % stored, age)
        return (self._ptr - 1 - age) % self.capacity

    def _weights(
        self, d_raw: np.ndarray, norm: np.ndarray, k: int = 0, d_valid: np.ndarray | None = None
    ) -> np.ndarray:
        """IS weights ``[T, B]`` of a composite batch (the one place ``recent_weight`` is read).

        One |T|: ``d_raw [T, B - k]`` are D's raw weights, the k recent positions come first. Per-run
        |T|: ``d_raw [T, B]`` with ``d_valid [T, B]`` marking D's positions; the others are recent."""
        if d_valid is None:
            T = d_raw.shape[0]

            def place(rec: np.ndarray, d: np.ndarray) -> np.ndarray:
                return np.concatenate([np.broadcast_to(rec, (T, k)), d], axis=1)

            def mean(d: np.ndarray) -> np.ndarray:
                return d.mean(axis=1, keepdims=True)
        else:

            def place(rec: np.ndarray, d: np.ndarray) -> np.ndarray:
                return np.where(d_valid, d, np.broadcast_to(rec, d.shape))

            def mean(d: np.ndarray) -> np.ndarray:
                return (d * d_valid).sum(axis=1, keepdims=True) / d_valid.sum(axis=1, keepdims=True)

        if self.recent_weight == "joint":  # every j in B normalised together; T's raw weight is 1
            return place(np.ones((1, 1)), d_raw) / np.maximum(norm, 1.0)
        d_w = d_raw / norm
        if self.recent_weight == "one":
            return place(np.ones((1, 1)), d_w)
        return place(mean(d_w), d_w)  # mean

    def update_priorities(self, indices: ArrayLike, td_abs: ArrayLike, runs: ArrayLike | None = None) -> None:
        """As ``PrioritisedReplay.update_priorities`` for the D part ``[..., recent:]``; with ``staging`` the
        recent part ``[..., :recent]`` sets the priorities its transitions will carry into D. With per-run
        |T| the D part of tree t's row starts at its own k_t. ``runs`` (bool ``[R]``): only those runs'
        leaves, staged priorities and running max change; forgotten transitions are skipped."""
        idx, td = self._check_priority_args(indices, td_abs)
        trees = self._tree_mask(runs)
        k = self.recent
        if idx.shape[-1] <= k:
            raise ValueError(
                f"update_priorities: composite batches are longer than recent={k} "
                f"(the first {k} entries are the recent part), got B={idx.shape[-1]}"
            )
        if self._k_tree is not None:
            B = idx.shape[-1]
            kt = self._k_tree[:, None]
            width = B - int(kt.min())
            # tree t's D entries, packed to the left; the rest repeat its first D entry (same slot and
            # |δ|, so writing it twice changes nothing)
            m = np.arange(width, dtype=np.int64)[None, :]
            at = np.where(m < B - kt, kt + m, kt)
            idx2, td2 = idx.reshape(self.num_trees, B), td.reshape(self.num_trees, B)
            self._apply_priorities(np.take_along_axis(idx2, at, 1), np.take_along_axis(td2, at, 1), trees)
            return
        if self.staging:
            self.flush()
            p = self._priority(td[..., :k]).reshape(self.num_trees, k)  # oldest..newest of T
            order = (self._added - k + np.arange(k)) % k
            forgetting = self._forget_active()
            if trees is None and not forgetting:
                self._stage_p[:, order] = p
            else:
                write = np.ones((self.num_trees, k), dtype=bool) if trees is None else np.repeat(trees[:, None], k, 1)
                if forgetting:  # position j holds the transition of age k - 1 - j: only post-forget ones
                    write &= (k - 1 - np.arange(k))[None, :] < self._tree_stored()[:, None]
                self._stage_p[:, order] = np.where(write, p, self._stage_p[:, order])
        self._apply_priorities(idx[..., k:], td[..., k:], trees)

    def state_dict(self) -> dict[str, Any]:
        state = super().state_dict()
        state["recent"] = self._recent_arg  # ("added", ReplayBuffer's, gives T's FIFO order)
        state["stage_p"] = torch.from_numpy(self._stage_p.copy())
        return state

    def load_state_dict(self, state: dict[str, Any]) -> None:
        if state.get("recent") != self._recent_arg:
            raise ValueError(
                f"load_state_dict: recent mismatch: checkpoint has {state.get('recent')!r}, "
                f"this buffer has {self._recent_arg!r}"
            )
        super().load_state_dict(state)  # restores _added ("added"; older checkpoints: len)
        if "stage_p" in state:
            self._stage_p = _to_numpy(state["stage_p"]).astype(np.float64).copy()


def make_buffer(
    cfg: ReplayConfig, num_runs: int, n_agents: int, obs_dim: int, act_dim: int, seed: int, groups: int | None = None
) -> ReplayBuffer:
    """Build the buffer ``cfg.kind`` names: the one place the replay kind is read.

    ``groups``: sampling groups per run (``LearnerConfig.agent_groups``; default ``n_agents``).
    """
    classes: dict[str, type[ReplayBuffer]] = {
        "uniform": UniformReplay,
        "prioritised": PrioritisedReplay,
        "composite": CompositeReplay,
    }
    if cfg.kind not in classes:
        raise ValueError(f"replay.kind must be one of uniform, prioritised, composite, got {cfg.kind!r}")
    return classes[cfg.kind](cfg, num_runs, n_agents, obs_dim, act_dim, seed, groups)
