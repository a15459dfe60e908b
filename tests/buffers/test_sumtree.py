"""The vectorised sum-tree against naive cumulative sums."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from macph.buffers import SumTree


def assert_consistent(tree: SumTree) -> None:
    """Every internal node equals the sum of its children, exactly, in every tree."""
    t = tree._tree
    L = tree.n_leaves
    nodes = np.arange(1, L)
    np.testing.assert_array_equal(t[:, nodes], t[:, 2 * nodes] + t[:, 2 * nodes + 1])


def first_slot_exceeding(leaves: np.ndarray, mass: np.ndarray) -> np.ndarray:
    """Naive answer of find_prefixsum: first slot whose inclusive cumsum > mass, per row."""
    cums = np.cumsum(leaves, axis=1)
    return np.stack([np.searchsorted(c, m, side="right") for c, m in zip(cums, mass)])


def test_layout_and_rounding() -> None:
    tree = SumTree(3, 37)
    assert tree.n_leaves == 64 and tree.depth == 6 and tree._tree.shape == (3, 128)
    assert SumTree(1, 1).n_leaves == 1 and SumTree(1, 64).n_leaves == 64


def test_random_updates_match_naive_cumsum() -> None:
    """Thousands of random updates (with duplicates) on several trees; integer leaves keep the
    arithmetic exact, so the prefix-sum invariant is checked exactly, boundaries included."""
    rng = np.random.default_rng(0)
    T, C = 3, 37
    tree = SumTree(T, C)
    naive = np.zeros((T, C))
    written = np.zeros((T, C), dtype=bool)
    for it in range(3000):
        K = int(rng.integers(1, 9))
        slots = rng.integers(0, C, (T, K))
        values = rng.integers(0, 10, (T, K)).astype(np.float64)  # zeros included
        tree.update(slots, values)
        for t in range(T):  # the naive model: sequential writes, last one wins
            for k in range(K):
                naive[t, slots[t, k]] = values[t, k]
                written[t, slots[t, k]] = True
        if it % 50 == 0 or it == 2999:
            np.testing.assert_array_equal(tree.total(), naive.sum(axis=1))
            np.testing.assert_array_equal(tree.leaves(), naive)
            expected_min = np.where(written, naive, np.inf).min(axis=1)
            np.testing.assert_array_equal(tree.min(), expected_min)
            assert_consistent(tree)
            tot = naive.sum(axis=1)
            # integer masses hit the cumsum boundaries exactly; half-integers fall between
            mass = np.floor(rng.random((T, 40)) * tot[:, None]) + rng.choice([0.0, 0.5], (T, 40))
            mass = np.minimum(mass, tot[:, None] - 0.5)
            np.testing.assert_array_equal(tree.find_prefixsum(mass), first_slot_exceeding(naive, mass))


def test_float_leaves_prefix_invariant() -> None:
    rng = np.random.default_rng(1)
    T, C = 4, 1000
    tree = SumTree(T, C)
    leaves = rng.random((T, C)) ** 3
    tree.update(np.tile(np.arange(C), (T, 1)), leaves)
    np.testing.assert_allclose(tree.total(), leaves.sum(axis=1), rtol=1e-12)
    mass = rng.random((T, 5000)) * leaves.sum(axis=1, keepdims=True)
    slots = tree.find_prefixsum(mass)
    cums = np.cumsum(leaves, axis=1)
    hi = np.take_along_axis(cums, slots, 1)
    lo = hi - np.take_along_axis(leaves, slots, 1)
    tol = 1e-9 * cums[:, -1:]
    assert np.all(lo <= mass + tol) and np.all(mass < hi + tol)


def test_duplicates_in_one_update_last_wins() -> None:
    tree = SumTree(2, 8)
    tree.update(np.array([[2, 2, 2, 5], [1, 1, 3, 1]]), np.array([[1.0, 5.0, 3.0, 2.0], [4.0, 6.0, 1.0, 7.0]]))
    np.testing.assert_array_equal(tree.leaves()[0], [0, 0, 3, 0, 0, 2, 0, 0])
    np.testing.assert_array_equal(tree.leaves()[1], [0, 7, 0, 1, 0, 0, 0, 0])
    np.testing.assert_array_equal(tree.total(), [5.0, 8.0])
    assert_consistent(tree)


def test_trees_are_independent() -> None:
    tree = SumTree(3, 16)
    tree.update(np.array([[0], [0], [0]]), np.array([[1.0], [2.0], [3.0]]))
    before = tree._tree[[0, 2]].copy()
    # write only tree 1 (the other rows rewrite their own current values)
    tree.update(np.array([[0], [7], [0]]), np.array([[1.0], [9.0], [3.0]]))
    np.testing.assert_array_equal(tree._tree[[0, 2]], before)
    np.testing.assert_array_equal(tree.total(), [1.0, 11.0, 3.0])
    np.testing.assert_array_equal(tree.find_prefixsum(np.array([[0.5], [2.5], [2.5]])), [[0], [7], [0]])


def test_update_columns_equals_update_and_set_leaves_is_bit_exact() -> None:
    rng = np.random.default_rng(2)
    T, C = 3, 100
    a, b, c = SumTree(T, C), SumTree(T, C), SumTree(T, C)
    for _ in range(50):
        cols = rng.integers(0, C, 7)
        vals = rng.random((T, 7))
        a.update_columns(cols, vals)
        b.update(np.tile(cols, (T, 1)), vals)
    np.testing.assert_array_equal(a._tree, b._tree)
    # a rebuild from the leaves reproduces the incrementally maintained tree bit for bit
    c.set_leaves(a.leaves(int(a._high_water.max())))
    np.testing.assert_array_equal(c._tree, a._tree)
    # set_leaves with fewer leaves clears the rest
    c.set_leaves(a.leaves(10))
    assert np.all(c.leaves()[:, 10:] == 0)
    assert_consistent(c)
    np.testing.assert_allclose(c.total(), a.leaves(10).sum(axis=1))


def test_wide_band_and_narrow_band_paths_agree() -> None:
    """update() repairs by slices when the slots are packed and by paths when scattered."""
    rng = np.random.default_rng(3)
    T, C = 2, 4096
    tree = SumTree(T, C)
    tree.update(np.tile(np.arange(C), (T, 1)), rng.random((T, C)))  # band
    tree.update(rng.integers(0, C, (T, 5)), rng.random((T, 5)))  # paths
    tree.update(np.tile(np.arange(100, 140), (T, 1)), rng.random((T, 40)))  # band
    assert_consistent(tree)
    np.testing.assert_allclose(tree.total(), tree.leaves().sum(axis=1), rtol=1e-12)


def test_stratified_sample_segments_and_clamp() -> None:
    tree = SumTree(2, 8)
    tree.update(np.array([[0, 1, 2, 3], [0, 1, 2, 3]]), np.array([[1.0, 1, 1, 1], [0, 0, 5, 0]]))
    rng = np.random.default_rng(0)
    s = tree.stratified_sample(4, rng, 4)
    np.testing.assert_array_equal(s[0], [0, 1, 2, 3])  # one draw in each equal-mass segment
    np.testing.assert_array_equal(s[1], [2, 2, 2, 2])  # all mass in slot 2
    assert np.all(np.diff(s, axis=1) >= 0)
    # a mass at the very top walks right past the filled slots: the clamp brings it back
    assert tree.find_prefixsum(np.array([[4.0], [5.0]]))[0, 0] == 7
    np.testing.assert_array_equal(np.minimum(tree.find_prefixsum(np.array([[4.0], [5.0]])), 3), [[3], [3]])
    with pytest.raises(ValueError, match="empty"):
        tree.stratified_sample(4, rng, 0)


def test_min_of_empty_and_partial_trees() -> None:
    tree = SumTree(2, 8)
    assert np.all(np.isinf(tree.min()))
    tree.update(np.array([[3], [0]]), np.array([[0.5], [2.0]]))
    # tree 0 has written slots 0..3 (high-water), the unwritten ones below count as 0
    np.testing.assert_array_equal(tree.min(), [0.0, 2.0])


def test_validation() -> None:
    tree = SumTree(2, 5)
    with pytest.raises(ValueError, match=r"slots must lie in \[0, 5\)"):
        tree.update(np.array([[5], [0]]), np.ones((2, 1)))
    with pytest.raises(ValueError, match="finite and >= 0"):
        tree.update(np.array([[1], [0]]), np.array([[-1.0], [1.0]]))
    with pytest.raises(ValueError, match="num_trees=2"):
        tree.update(np.array([[1]]), np.ones((1, 1)))
    with pytest.raises(ValueError, match="integers"):
        tree.update(np.array([[1.0], [0.0]]), np.ones((2, 1)))
    with pytest.raises(ValueError, match="capacity must be > 0"):
        SumTree(1, 0)


@settings(max_examples=40, deadline=None)
@given(
    st.lists(st.tuples(st.integers(0, 12), st.integers(0, 50)), min_size=1, max_size=40),
)
def test_property_single_tree(writes: list[tuple[int, int]]) -> None:
    C = 13
    tree = SumTree(1, C)
    naive = np.zeros(C)
    for slot, value in writes:
        tree.update(np.array([[slot]]), np.array([[float(value)]]))
        naive[slot] = value
    assert tree.total()[0] == naive.sum()
    assert_consistent(tree)
    if naive.sum() > 0:
        mass = np.arange(0, naive.sum(), 0.5)[None, :]
        np.testing.assert_array_equal(tree.find_prefixsum(mass), first_slot_exceeding(naive[None], mass))
