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
            A ``Batch`` (shapes in ``batch.py``); weights are ones for uniform replay.

        Raises:
            ValueError: if fewer than ``batch_size`` transitions are stored, or for a bad argument.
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
    def update_priorities(self, indices: ArrayLike, td_abs: ArrayLike) -> None:  # noqa: B027 - uniform: no-op
        """Set new priorities from absolute TD errors (``[R, N, B]`` each; no-op for uniform)."""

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
        if size and data.ctypes.data != self._np.ctypes.data:  # skip a state_dict of this very buffer
            self._np[:size] = data  # numpy handles any other overlap
        # Clear only what this buffer had filled beyond the restored part; never-filled slots are
        # still untouched zero pages.
        self._np[size : max(size, self._size)] = 0.0
        self._size, self._ptr = size, ptr
        self._rng.bit_generator.state = state["rng"]


class UniformReplay(ReplayBuffer):
    """MADDPG's replay: every (run, agent) draws B slots uniformly, with replacement, from the
    filled part of its run's ring (``make_index``). Weights are ones."""

    kind = "uniform"

    def _draw(self, batch_size: int, beta: float) -> tuple[np.ndarray, np.ndarray]:
        shape = (self.num_runs, self.groups, batch_size)
        # floor(u * len) rather than rng.integers: a fixed number of draws per call, so run r's
        # uniforms never depend on anything but the call sequence (see the module docstring).
        u = self._rng.random(shape)
        idx = np.minimum((u * self._size).astype(np.int64), self._size - 1)
        return idx, np.ones(shape, dtype=np.float32)

    def sample_recent(self, batch_size: int, window: int) -> Batch:
        """A minibatch whose every (run, group) draws ``batch_size`` slots uniformly, with replacement, from the
        ``window`` newest transitions of its run (all stored ones when fewer are stored): ERE's draw (Wang &
        Ross 2019; ``LearnerConfig.ere`` computes the window). The same number of uniforms as :meth:`sample`
        (``[R, L, B]``, mapped by ``floor(u·c)`` onto the c = min(window, len) newest slots), so run r's batch
        depends only on its own data and the call sequence; weights are ones.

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
        c = min(int(window), self._size)
        shape = (self.num_runs, self.groups, int(batch_size))
        u = self._rng.random(shape)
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
        prob = self.tree.get(slots) / self.tree.total()[:, None]
        w = (n * prob) ** (-beta)
        if self.weight_norm == "batch":
            norm = w.max(axis=1, keepdims=True)  # the paper's normalisation: by this batch's max weight
        else:  # baselines: by the largest possible weight, from the smallest priority stored
            p_min = self.tree.min(positive=self._zero_leaves) / self.tree.total()
            norm = ((n * p_min) ** (-beta))[:, None]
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

    def update_priorities(self, indices: ArrayLike, td_abs: ArrayLike) -> None:
        """p = |td| + eps per sampled slot; leaf = p^alpha; the running max takes p.

        Args:
            indices: ``[R, N, B]`` slots (``Batch.indices``).
            td_abs: ``[R, N, B]`` absolute TD errors of those transitions (the abs is re-taken).

        A slot repeated within one (run, agent) row keeps the value of its last occurrence. With
        ``groups = 1`` the agents' batches are one shared draw, and a slot takes the max over agents.
        """
        idx, td = self._check_priority_args(indices, td_abs)
        self._apply_priorities(idx, td)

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

    def _apply_priorities(self, idx: np.ndarray, td: np.ndarray) -> None:
        if idx.shape[-1] == 0:
            return
        self.flush()  # new entries first take the *old* max priority
        p = self._priority(td).reshape(self.num_trees, -1)
        self.tree.update(idx.reshape(self.num_trees, -1), p**self.alpha)
        self._max_p = np.maximum(self._max_p, p.max(axis=1))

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
        self._added = 0  # transitions ever added per run (staging: the FIFO order of T)
        # staging: the priority (before alpha) each transition in T will carry into D, by add order
        # modulo recent; NaN = not yet set (takes the new-entry priority on leaving T).
        self._stage_p = np.full((self.num_trees, self.recent), np.nan)

    def _on_add(self) -> None:
        super()._on_add()
        self._added += 1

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
        slots = np.where(is_recent, (self._ptr - kt + j) % self.capacity, np.take_along_axis(d_slots, d_at, 1))
        w = self._weights(np.take_along_axis(d_raw, d_at, 1), norm, d_valid=~is_recent)
        shape = (self.num_runs, self.groups, batch_size)
        return slots.reshape(shape), w.reshape(shape)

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

    def update_priorities(self, indices: ArrayLike, td_abs: ArrayLike) -> None:
        """As ``PrioritisedReplay.update_priorities`` for the D part ``[..., recent:]``; with ``staging`` the
        recent part ``[..., :recent]`` sets the priorities its transitions will carry into D. With per-run
        |T| the D part of tree t's row starts at its own k_t."""
        idx, td = self._check_priority_args(indices, td_abs)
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
            self._apply_priorities(np.take_along_axis(idx2, at, 1), np.take_along_axis(td2, at, 1))
            return
        if self.staging:
            self.flush()
            p = self._priority(td[..., :k]).reshape(self.num_trees, k)  # oldest..newest of T
            order = (self._added - k + np.arange(k)) % k
            self._stage_p[:, order] = p
        self._apply_priorities(idx[..., k:], td[..., k:])

    def state_dict(self) -> dict[str, Any]:
        state = super().state_dict()
        state["recent"] = self._recent_arg
        state["added"] = self._added
        state["stage_p"] = torch.from_numpy(self._stage_p.copy())
        return state

    def load_state_dict(self, state: dict[str, Any]) -> None:
        if state.get("recent") != self._recent_arg:
            raise ValueError(
                f"load_state_dict: recent mismatch: checkpoint has {state.get('recent')!r}, "
                f"this buffer has {self._recent_arg!r}"
            )
        super().load_state_dict(state)
        self._added = int(state.get("added", self._size))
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
