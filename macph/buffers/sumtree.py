"""Sum-trees vectorised over many independent trees (one per (run, agent) pair).

Layout (the OpenAI baselines ``SegmentTree`` layout, with a leading tree axis): one float64 array
``[T, 2 * L]`` where ``L`` is the capacity rounded up to a power of two. Index 0 of every row is
unused, the root is index 1, node ``i`` has children ``2i`` and ``2i + 1``, and the leaf of slot
``j`` is ``L + j``. Every operation works on all T trees at once; the only Python loops run over the
``log2(L)`` tree levels, never over trees or batch elements.

Invariant kept by every write: each internal node equals ``fl(left + right)`` of its *current*
children. Writes recompute their ancestors from the children level by level (they never add
deltas), so the tree is the same, bit for bit, whatever sequence of writes produced its leaves; a
rebuild from the leaves (``set_leaves``) therefore reproduces it exactly.

There is no separate min-tree: prioritised replay normalises its importance weights by the batch
maximum (the paper's choice), so the minimum is never on a hot path, and a second ``[T, 2L]``
float64 tree would cost 250 MB at R=5, N=3, capacity 1e6. ``min()`` scans the written leaves
instead (O(T * written)).
"""

from __future__ import annotations

import numpy as np

__all__ = ["SumTree"]


class SumTree:
    """``num_trees`` independent sum-trees over ``capacity`` slots each.

    Args:
        num_trees: T, the number of independent trees (runs x agents for replay).
        capacity: slots per tree; rounded up to a power of two internally (``n_leaves``).
    """

    def __init__(self, num_trees: int, capacity: int) -> None:
        if num_trees <= 0:
            raise ValueError(f"num_trees must be > 0, got {num_trees}")
        if capacity <= 0:
            raise ValueError(f"capacity must be > 0, got {capacity}")
        self.num_trees = int(num_trees)
        self.capacity = int(capacity)
        self.n_leaves = 1 << max(0, (self.capacity - 1).bit_length())
        self.depth = self.n_leaves.bit_length() - 1  # levels below the root
        self._width = 2 * self.n_leaves
        # np.zeros maps fresh zero pages lazily: untouched parts of a huge tree cost no memory.
        self._tree = np.zeros((self.num_trees, self._width), dtype=np.float64)
        self._flat = self._tree.reshape(-1)  # a view: flat fancy indexing is faster than 2-D
        self._row_base = np.arange(self.num_trees, dtype=np.int64)[:, None] * self._width
        # One past the highest slot ever written, per tree: the "filled" leaves for min().
        self._high_water = np.zeros(self.num_trees, dtype=np.int64)

    # ------------------------------------------------------------------ reads
    def total(self) -> np.ndarray:
        """Sum of all leaves of every tree, ``[T]`` float64 (a copy)."""
        return self._tree[:, 1].copy()

    def min(self, positive: bool = False) -> np.ndarray:
        """Minimum over the written leaves (slots below the high-water mark), ``[T]``; with ``positive``,
        over the written leaves > 0 only (leaves held at 0 are not part of the distribution).

        ``+inf`` for a tree nothing was written to. Costs a scan of the written leaves.
        """
        m = int(self._high_water.max())
        if m == 0:
            return np.full(self.num_trees, np.inf)
        leaves = self._tree[:, self.n_leaves : self.n_leaves + m]
        written = np.arange(m)[None, :] < self._high_water[:, None]
        if positive:
            written = written & (leaves > 0)
        return np.min(leaves, axis=1, where=written, initial=np.inf)

    def max_range(self, start: int, count: int) -> np.ndarray:
        """Maximum of the leaves at slots ``(start + j) % capacity``, ``j < count``, per tree ``[T]``
        (``-inf`` for an empty range). Reads views, no copy of the leaves."""
        out = np.full(self.num_trees, -np.inf)
        count = min(int(count), self.capacity)
        if count <= 0:
            return out
        start = int(start) % self.capacity
        leaves = self._tree[:, self.n_leaves : self.n_leaves + self.capacity]
        end = start + count
        np.maximum(out, leaves[:, start : min(end, self.capacity)].max(axis=1), out=out)
        if end > self.capacity:
            np.maximum(out, leaves[:, : end - self.capacity].max(axis=1), out=out)
        return out

    def get(self, slots: np.ndarray) -> np.ndarray:
        """Leaf values at ``slots [T, K]`` -> ``[T, K]`` float64."""
        slots = self._check_slots(slots)
        return self._flat[self._row_base + self.n_leaves + slots]

    def leaves(self, n: int | None = None) -> np.ndarray:
        """A copy of the first ``n`` leaves of every tree (all ``capacity`` by default), ``[T, n]``."""
        n = self.capacity if n is None else int(n)
        return self._tree[:, self.n_leaves : self.n_leaves + n].copy()

    # ------------------------------------------------------------------ writes
    def update(self, slots: np.ndarray, values: np.ndarray) -> None:
        """Set leaf ``slots[t, k]`` of tree t to ``values[t, k]`` and repair the ancestors.

        Args:
            slots: ``[T, K]`` integer slots in ``[0, capacity)``.
            values: ``[T, K]`` finite, non-negative leaf values (broadcastable to ``slots``).

        A slot repeated within a row takes the value of its *last* occurrence (as sequential
        writes would). Ancestors are recomputed from their children, one level at a time.
        """
        slots = self._check_slots(slots)
        values = np.broadcast_to(np.asarray(values, dtype=np.float64), slots.shape)
        if slots.size == 0:
            return
        if not np.all(np.isfinite(values)) or np.any(values < 0):
            raise ValueError("sum-tree values must be finite and >= 0")
        flat = (self._row_base + self.n_leaves + slots).reshape(-1)
        vals = values.reshape(-1)
        # Sort by flat leaf index (stable, so equal indices keep their write order) and keep the
        # last of each run: deterministic "last write wins", and ancestors come out sorted too,
        # which lets every level below drop duplicates by comparing neighbours.
        order = np.argsort(flat, kind="stable")
        flat = flat[order]
        vals = vals[order]
        last = np.empty(flat.shape, dtype=bool)
        last[:-1] = flat[1:] != flat[:-1]
        last[-1] = True
        flat = flat[last]
        self._flat[flat] = vals[last]
        self._high_water = np.maximum(self._high_water, slots.max(axis=1) + 1)

        lo, hi = int(slots.min()), int(slots.max())
        # Slice arithmetic costs ~1/10 of a gather per node: use the band when it is not much
        # bigger than the paths (T * band nodes vs. unique leaves * depth).
        if self.num_trees * (hi - lo + 1) <= 8 * self.depth * flat.size:
            # Few distinct paths packed in a narrow band (the common case for appends): recompute
            # the band of every level with contiguous slices, cheaper than gathers.
            self._rebuild_range(lo, hi)
        else:
            self._repair_paths(flat)

    def update_columns(self, slots: np.ndarray, values: np.ndarray) -> None:
        """Write the same ``slots [K]`` in every tree: leaf ``slots[k]`` of tree t := ``values[t, k]``.

        The fast path for appends (every tree gets the new slot at once). ``values`` broadcasts to
        ``[T, K]``; a repeated slot takes its last value, as in ``update``.
        """
        slots = np.asarray(slots)
        if slots.ndim != 1:
            raise ValueError(f"slots must be 1-D [K], got {slots.shape}")
        cols = self._check_slots(np.broadcast_to(slots, (self.num_trees, slots.size)))[0]
        values = np.broadcast_to(np.asarray(values, dtype=np.float64), (self.num_trees, cols.size))
        if cols.size == 0:
            return
        if not np.all(np.isfinite(values)) or np.any(values < 0):
            raise ValueError("sum-tree values must be finite and >= 0")
        order = np.argsort(cols, kind="stable")  # K elements only: cheap, and leaves paths sorted
        cols = cols[order]
        last = np.empty(cols.shape, dtype=bool)
        last[:-1] = cols[1:] != cols[:-1]
        last[-1] = True
        cols = cols[last]
        self._tree[:, self.n_leaves + cols] = values[:, order[last]]
        self._high_water = np.maximum(self._high_water, int(cols[-1]) + 1)
        lo, hi = int(cols[0]), int(cols[-1])
        if (hi - lo + 1) <= 2 * self.depth * cols.size:
            self._rebuild_range(lo, hi)
            return
        node = cols + self.n_leaves
        t = self._tree
        for _ in range(self.depth):
            node = node >> 1
            keep = np.empty(node.shape, dtype=bool)
            keep[0] = True
            keep[1:] = node[1:] != node[:-1]
            node = node[keep]
            t[:, node] = t[:, 2 * node] + t[:, 2 * node + 1]

    def set_leaves(self, leaves: np.ndarray) -> None:
        """Replace the leaves by ``leaves [T, n]`` (slots ``>= n`` become 0) and rebuild every tree.

        Gives exactly the tree that writing those leaves one by one would give (see the module
        docstring's invariant); used to restore a tree from its saved leaves.
        """
        leaves = np.asarray(leaves, dtype=np.float64)
        if leaves.ndim != 2 or leaves.shape[0] != self.num_trees or leaves.shape[1] > self.capacity:
            raise ValueError(f"leaves must be [num_trees={self.num_trees}, n <= {self.capacity}], got {leaves.shape}")
        if not np.all(np.isfinite(leaves)) or np.any(leaves < 0):
            raise ValueError("sum-tree values must be finite and >= 0")
        n = leaves.shape[1]
        # Only leaves below the old high-water mark can be non-zero beyond n: clear those and
        # rebuild that band, leaving never-touched (lazily mapped) pages alone.
        top = max(n, int(self._high_water.max()))
        self._tree[:, self.n_leaves : self.n_leaves + n] = leaves
        self._tree[:, self.n_leaves + n : self.n_leaves + top] = 0.0
        self._high_water[:] = n
        if top > 0:
            self._rebuild_range(0, top - 1)

    def clear(self, trees: np.ndarray) -> None:
        """Set every leaf of the trees ``trees`` (bool ``[T]``) to 0, leaving the other trees untouched.

        Zeroes only the leaves below the high-water mark and their ancestors' bands (every other node
        is already 0), so each cleared node is ``fl(0 + 0)`` of its children: the invariant holds.
        """
        trees = np.asarray(trees, dtype=bool)
        if trees.shape != (self.num_trees,):
            raise ValueError(f"trees must be a bool mask [num_trees={self.num_trees}], got {trees.shape}")
        rows = np.flatnonzero(trees)
        hw = int(self._high_water.max())
        if rows.size == 0 or hw == 0:
            return
        a, b = self.n_leaves, self.n_leaves + hw - 1
        t = self._tree
        t[rows, a : b + 1] = 0.0
        while a > 1:
            a, b = a >> 1, b >> 1
            t[rows, a : b + 1] = 0.0

    # ------------------------------------------------------------------ search
    def find_prefixsum(self, mass: np.ndarray) -> np.ndarray:
        """For each ``mass[t, k]``, the first slot of tree t whose inclusive prefix sum exceeds it.

        Args:
            mass: ``[T, K]`` masses, normally in ``[0, total[t])``.

        Returns:
            ``[T, K]`` int64 slots. A mass ``>= total`` walks to the right edge (the caller clamps).
        """
        mass = np.array(mass, dtype=np.float64, copy=True)
        if mass.ndim != 2 or mass.shape[0] != self.num_trees:
            raise ValueError(f"mass must be [num_trees={self.num_trees}, K], got {mass.shape}")
        base = self._row_base  # [T, 1]: flat index of each row's node 0
        node = np.repeat(base + 1, mass.shape[1], axis=1)  # flat index of the root, [T, K]
        flat = self._flat
        for _ in range(self.depth):
            left = 2 * node - base  # flat index of the left child
            left_sum = flat[left]
            # baselines' rule: go left if the left subtree holds more than the mass, else skip it.
            go_right = left_sum <= mass
            mass -= left_sum * go_right
            node = left + go_right
        node -= base
        return node - self.n_leaves

    def stratified_sample(
        self, k: int, rng: np.random.Generator, n_filled: int | np.ndarray, counts: np.ndarray | None = None
    ) -> np.ndarray:
        """Draw ``k`` slots per tree with probability proportional to the leaves, stratified.

        Tree t's total is split into k equal segments and one mass is drawn uniformly in each
        (the PER paper / baselines scheme). Exactly ``T * k`` uniforms are drawn, whatever the
        trees hold, so the draws a tree receives do not depend on any other tree's contents.

        Args:
            k: samples per tree.
            rng: the numpy generator to draw from.
            n_filled: filled slots per tree (int or ``[T]``); results are clamped below it, which
                only matters when rounding pushes a mass past the last non-zero leaf.
            counts: optional int ``[T]``, each in ``[1, k]``: tree t draws only ``counts[t]`` stratified
                samples (its total split into ``counts[t]`` segments), in columns ``< counts[t]``; its
                other columns repeat column 0. Still ``T * k`` uniforms are drawn. None = k for all.

        Returns:
            ``[T, k]`` int64 slots, ascending within each row (within its first ``counts[t]`` columns).
        """
        if k <= 0:
            raise ValueError(f"k must be > 0, got {k}")
        n_filled = np.broadcast_to(np.asarray(n_filled, dtype=np.int64), (self.num_trees,))
        if np.any(n_filled <= 0):
            raise ValueError("cannot sample from an empty tree (n_filled must be >= 1)")
        u = rng.random((self.num_trees, k))
        if counts is None:
            segment = self._tree[:, 1] / k
            mass = (np.arange(k)[None, :] + u) * segment[:, None]
        else:
            counts = np.asarray(counts, dtype=np.int64)
            if counts.shape != (self.num_trees,) or counts.min() < 1 or counts.max() > k:
                raise ValueError(f"counts must be [num_trees={self.num_trees}] ints in [1, {k}], got {counts}")
            segment = self._tree[:, 1] / counts
            mass = (np.arange(k)[None, :] + u) * segment[:, None]
            mass = np.where(np.arange(k)[None, :] < counts[:, None], mass, mass[:, :1])
        slots = self.find_prefixsum(mass)
        return np.minimum(slots, (n_filled - 1)[:, None])

    # ------------------------------------------------------------------ internals
    def _check_slots(self, slots: np.ndarray) -> np.ndarray:
        slots = np.asarray(slots)
        if slots.ndim != 2 or slots.shape[0] != self.num_trees:
            raise ValueError(f"slots must be [num_trees={self.num_trees}, K], got {slots.shape}")
        if slots.dtype.kind not in "iu":
            raise ValueError(f"slots must be integers, got dtype {slots.dtype}")
        if slots.size and (slots.min() < 0 or slots.max() >= self.capacity):
            raise ValueError(f"slots must lie in [0, {self.capacity}), got [{slots.min()}, {slots.max()}]")
        return slots.astype(np.int64, copy=False)

    def _rebuild_range(self, lo: int, hi: int) -> None:
        """Recompute, in every tree, all ancestors of the leaves of slots ``lo..hi`` (inclusive)."""
        a, b = self.n_leaves + lo, self.n_leaves + hi
        t = self._tree
        while a > 1:
            a, b = a >> 1, b >> 1
            t[:, a : b + 1] = t[:, 2 * a : 2 * b + 2 : 2] + t[:, 2 * a + 1 : 2 * b + 2 : 2]

    def _repair_paths(self, flat_leaves: np.ndarray) -> None:
        """Recompute the ancestors of the given sorted, unique flat leaf indices, level by level.

        Deep levels, where the paths are (nearly) disjoint, are repaired by gathers along the paths,
        without removing duplicates: two paths that merge compute the same parent from the same
        children, so writing it twice is harmless and cheaper than compressing the index arrays.
        Once a level has no more nodes than there are paths, the rest is rebuilt with whole-level
        slices (cheaper than gathers). Every node still ends up ``fl(left + right)`` of its current
        children, level by level, so the tree is bit for bit what any other order of repair gives.
        """
        T, K = self.num_trees, flat_leaves.size
        row = flat_leaves // self._width
        base = row * self._width  # flat index of each entry's row start
        node = flat_leaves - base  # node index within the row (leaf level: n_leaves + slot)
        flat = self._flat
        width = self.n_leaves  # nodes per tree on the current level
        lo = int(node.min()) - self.n_leaves
        hi = int(node.max()) - self.n_leaves
        tmp = np.empty_like(node)
        while width > 1 and T * width > 2 * K:
            node >>= 1
            width >>= 1
            np.left_shift(node, 1, out=tmp)
            tmp += base  # flat index of the left child
            vals = flat[tmp]
            tmp += 1
            vals += flat[tmp]
            np.add(node, base, out=tmp)
            flat[tmp] = vals
            lo, hi = lo >> 1, hi >> 1
        # the remaining levels: every node of the band [lo, hi] of the level, in every tree
        t = self._tree
        a, b = width + lo, width + hi
        while a > 1:
            a, b = a >> 1, b >> 1
            t[:, a : b + 1] = t[:, 2 * a : 2 * b + 2 : 2] + t[:, 2 * a + 1 : 2 * b + 2 : 2]
