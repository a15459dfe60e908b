"""Per-run ``forget``: a run stops sampling what it stored before, the other runs are untouched.

Stored values encode (step, run, agent) (see ``_helpers.transition``), so a sampled slot's step says
whether it was written before or after the forget. Expectations are small enough to check by hand.
"""

from __future__ import annotations

import io

import numpy as np
import pytest
import torch

from macph.buffers import CompositeReplay, PrioritisedReplay, ReplayBuffer, ReplayConfig, UniformReplay, make_buffer

from ._helpers import ACT, OBS, fill, step_at_slot

# (name, config) of every sampling variant
VARIANTS: dict[str, dict] = {
    "uniform": dict(kind="uniform"),
    "prioritised": dict(kind="prioritised"),
    "prioritised_buffer_norm": dict(kind="prioritised", weight_norm="buffer", new_priority="tree_max"),
    "composite": dict(kind="composite", recent=4),
    "composite_staging": dict(kind="composite", recent=4, staging=True),
    "composite_staging_buffer_norm": dict(kind="composite", recent=4, staging=True, weight_norm="buffer"),
    "composite_per_run_recent": dict(kind="composite", recent=(4, 3)),
}


def make(variant: str, R: int = 2, N: int = 2, capacity: int = 30, seed: int = 0, groups: int | None = None):  # noqa: ANN201
    cfg = ReplayConfig(capacity=capacity, **VARIANTS[variant])
    return make_buffer(cfg, R, N, OBS, ACT, seed=seed, groups=groups)


def run_steps(buf: ReplayBuffer, idx: np.ndarray, run: int, n_added: int) -> np.ndarray:
    """The steps stored at ``idx[run]``, read back from the gathered data as well as from the slot."""
    return step_at_slot(idx[run], n_added, buf.capacity)


def td_for(idx: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    return rng.random(idx.shape) * 3 + 0.01


# ---------------------------------------------------------------------------------------------- stored()
def test_stored_by_hand_including_a_wrapped_ring() -> None:
    buf = make("uniform", R=3, capacity=10)
    assert buf.stored().tolist() == [0, 0, 0] and buf.stored().dtype == np.int64
    fill(buf, 4)
    assert buf.stored().tolist() == [4, 4, 4]
    buf.forget([0])
    assert buf.stored().tolist() == [0, 4, 4] and len(buf) == 4 and buf._ptr == 4
    fill(buf, 3, start=4)
    assert buf.stored().tolist() == [3, 7, 7]
    buf.forget(np.array([False, True, False]))
    assert buf.stored().tolist() == [3, 0, 7]
    fill(buf, 8, start=7)  # 15 adds: the ring (10) wrapped; run 0 forgot at 4, run 1 at 7
    assert len(buf) == 10
    assert buf.stored().tolist() == [10, 8, 10]
    buf.forget(torch.tensor([True, False, False]))  # forgets again: only what is stored now
    assert buf.stored().tolist() == [0, 8, 10]
    buf.forget([])  # nothing selected: nothing changes
    assert buf.stored().tolist() == [0, 8, 10]
    fill(buf, 2, start=15)
    assert buf.stored().tolist() == [2, 10, 10]


def test_forget_rejects_bad_runs() -> None:
    buf = make("uniform", R=2)
    with pytest.raises(ValueError, match="shape"):
        buf.forget(np.array([True, False, True]))
    with pytest.raises(ValueError, match="lie in"):
        buf.forget([2])
    with pytest.raises(ValueError, match="lie in"):
        buf.forget([-1])
    with pytest.raises(ValueError, match="dtype"):
        buf.forget([0.5])


# ---------------------------------------------------------------------------------------------- sampling
@pytest.mark.parametrize("groups", [None, 1])
@pytest.mark.parametrize("variant", list(VARIANTS))
def test_forgetting_run_samples_only_new_slots_and_the_other_run_is_bit_identical(variant: str, groups) -> None:  # noqa: ANN001
    a, twin = make(variant, groups=groups), make(variant, groups=groups)
    rng_a, rng_t = np.random.default_rng(5), np.random.default_rng(5)
    B, m = 12, 40
    for buf in (a, twin):
        fill(buf, m)  # wraps the 30-slot ring
    for buf, rng in ((a, rng_a), (twin, rng_t)):  # give the pre-forget slots priorities (some big)
        b = buf.sample(B, 0.5)
        buf.update_priorities(b.indices, td_for(b.indices.numpy(), rng) * 10)
    a.forget([0])
    n_added = m
    for step in range(60):
        if step % 3 == 0:
            for buf in (a, twin):
                fill(buf, 1, start=n_added)
            n_added += 1
        ba, bt = a.sample(B, 0.5), twin.sample(B, 0.5)
        ia, wa = ba.indices.numpy(), ba.weights.numpy()
        it, wt = bt.indices.numpy(), bt.weights.numpy()
        assert np.isfinite(wa).all() and (wa > 0).all()
        # run 1 never forgot: the same slots, weights and data as its twin's, bit for bit
        np.testing.assert_array_equal(ia[1], it[1])
        np.testing.assert_array_equal(wa[1], wt[1])
        np.testing.assert_array_equal(ba.obs.numpy()[1], bt.obs.numpy()[1])
        # run 0 forgot at m adds: it samples only what was added afterwards
        n0 = n_added - m
        assert a.stored().tolist() == [min(n0, 30), min(n_added, 30)]
        steps0 = step_at_slot(ia[0], n_added, a.capacity)
        assert (steps0 >= m).all(), (step, steps0)
        np.testing.assert_array_equal(ba.obs.numpy()[0, ..., 0], np.broadcast_to(steps0[..., None], ba.obs.shape[1:4]))
        # the same td for run 1 in both; run 0's own
        td_a, td_t = td_for(ia, rng_a), td_for(it, rng_t)
        td_a[1] = td_t[1]
        a.update_priorities(ba.indices, td_a)
        twin.update_priorities(bt.indices, td_t)
    if isinstance(a, PrioritisedReplay):  # every leaf of a pre-forget transition of run 0 is 0
        a.flush()
        L = a.groups
        slots = np.arange(a.capacity)
        old = step_at_slot(slots, n_added, a.capacity) < m
        assert old.any()
        assert (a.tree.leaves()[:L, old] == 0).all()
        assert (a.tree.leaves()[:L, ~old] > 0).any()


@pytest.mark.parametrize("variant", list(VARIANTS))
def test_few_or_no_transitions_after_forget_give_finite_batches(variant: str) -> None:
    buf = make(variant, R=2, N=2, capacity=30)
    fill(buf, 20)
    buf.forget([0])
    B = 8
    for n0 in range(0, 6):  # 0 .. 5 new transitions: fewer than B, and than |T| + 1 with staging
        assert buf.stored()[0] == n0
        b = buf.sample(B, 1.0)
        w = b.weights.numpy()
        assert np.isfinite(w).all() and (w > 0).all()
        idx = b.indices.numpy()
        assert ((idx >= 0) & (idx < len(buf))).all()
        if n0 >= 1:  # this implementation fills such a batch with valid (post-forget) slots
            assert (step_at_slot(idx[0], 20 + n0, buf.capacity) >= 20).all()
        if n0 == 0:  # nothing to learn from: weights 1
            np.testing.assert_array_equal(w[0], 1.0)
        buf.update_priorities(b.indices, torch.rand(b.indices.shape))
        fill(buf, 1, start=20 + n0)


def test_global_size_still_raises() -> None:
    buf = make("prioritised")
    fill(buf, 3)
    buf.forget([0])
    with pytest.raises(ValueError, match="cannot sample"):
        buf.sample(4, 0.5)


def test_uniform_maps_the_same_uniforms_onto_the_newest_slots() -> None:
    a, twin = make("uniform", R=2, N=1, capacity=10), make("uniform", R=2, N=1, capacity=10)
    for buf in (a, twin):
        fill(buf, 13)  # ring wrapped: ptr = 3
    a.forget([0])
    for buf in (a, twin):
        fill(buf, 4, start=13)  # run 0 holds steps 13..16 in slots 3..6; ptr = 7
    u = np.random.Generator(np.random.PCG64(np.random.SeedSequence(0, spawn_key=(0x5245504C,)))).random((2, 1, 10))
    ia, it = a.sample(10, 0.4).indices.numpy(), twin.sample(10, 0.4).indices.numpy()
    np.testing.assert_array_equal(ia[0], 3 + np.floor(u[0] * 4).astype(np.int64))
    np.testing.assert_array_equal(it[0], np.floor(u[0] * 10).astype(np.int64))
    np.testing.assert_array_equal(ia[1], it[1])


def test_sample_recent_window_is_clipped_to_what_the_run_stored() -> None:
    a, twin = make("uniform", R=2, N=2, capacity=20), make("uniform", R=2, N=2, capacity=20)
    for buf in (a, twin):
        fill(buf, 25)
    a.forget([1])
    for buf in (a, twin):
        fill(buf, 3, start=25)
    for _ in range(20):
        ba, bt = a.sample_recent(8, window=6), twin.sample_recent(8, window=6)
        np.testing.assert_array_equal(ba.indices.numpy()[0], bt.indices.numpy()[0])  # run 0: window 6
        steps = step_at_slot(ba.indices.numpy()[1], 28, 20)
        assert set(steps.ravel()) <= {25, 26, 27}  # run 1: c = min(6, 3)
    a.forget([1])
    b = a.sample_recent(8, window=6)  # nothing stored: no exception
    assert b.indices.shape == (2, 2, 8)


# ---------------------------------------------------------------------------------------------- priorities
def _tiny_forgotten(weight_norm: str, new_priority: str = "running_max") -> PrioritisedReplay:
    """Run 0 of two: 5 transitions with priority 50, forgotten, then 3 new ones in slots 5, 6, 7."""
    cfg = ReplayConfig(kind="prioritised", capacity=8, alpha=0.5, weight_norm=weight_norm, new_priority=new_priority)
    buf = make_buffer(cfg, 2, 1, OBS, ACT, seed=3)
    assert isinstance(buf, PrioritisedReplay)
    fill(buf, 5)
    buf.update_priorities(np.broadcast_to(np.arange(5), (2, 1, 5)).copy(), np.full((2, 1, 5), 50.0))
    assert buf.max_priority[0, 0] == pytest.approx(50.0)
    buf.forget([0])
    assert buf.max_priority.tolist() == [[1.0], [pytest.approx(50.0)]]  # run 0: a fresh buffer's 1
    fill(buf, 3, start=5)
    buf.flush()
    np.testing.assert_array_equal(buf.tree.leaves()[0], [0, 0, 0, 0, 0, 1, 1, 1])  # new: 1^alpha
    return buf


P_NEW = np.array([1.0, 3.0, 8.0]) + 1e-6  # |td| + eps of slots 5, 6, 7


@pytest.mark.parametrize("weight_norm", ["batch", "buffer"])
def test_is_weights_of_a_forgetting_run_are_a_fresh_buffers(weight_norm: str) -> None:
    buf = _tiny_forgotten(weight_norm)
    idx = np.array([[[5, 6, 7]], [[0, 1, 2]]])
    buf.update_priorities(idx, np.array([[[1.0, 3.0, 8.0]], [[1.0, 1.0, 1.0]]]))
    leaf = np.sqrt(P_NEW)  # alpha = 0.5
    P = leaf / leaf.sum()  # only the 3 post-forget transitions
    seen = set()
    for _ in range(30):
        b = buf.sample(6, 1.0)  # beta = 1: raw weight 1 / (n P), n = 3 (not len = 8)
        i, w = b.indices.numpy()[0, 0], b.weights.numpy()[0, 0]
        assert set(i) <= {5, 6, 7}
        seen |= set(i.tolist())
        raw = 1.0 / (3 * P[i - 5])
        norm = raw.max() if weight_norm == "batch" else 1.0 / (3 * P.min())
        np.testing.assert_allclose(w, raw / norm, rtol=1e-6)
    assert seen == {5, 6, 7}
    # the same weights as a fresh buffer holding only those 3 transitions with the same priorities
    fresh = make_buffer(
        ReplayConfig(kind="prioritised", capacity=8, alpha=0.5, weight_norm=weight_norm), 1, 1, OBS, ACT, seed=3
    )
    fill(fresh, 3, start=5)
    fresh.update_priorities(np.array([[[0, 1, 2]]]), np.array([[[1.0, 3.0, 8.0]]]))
    fb = fresh.sample(3, 1.0)
    fi, fw = fb.indices.numpy()[0, 0], fb.weights.numpy()[0, 0]
    raw = 1.0 / (3 * P[fi])
    norm = raw.max() if weight_norm == "batch" else 1.0 / (3 * P.min())
    np.testing.assert_allclose(fw, raw / norm, rtol=1e-6)


def test_tree_max_new_priority_sees_only_valid_slots() -> None:
    buf = _tiny_forgotten("batch", new_priority="tree_max")
    buf.update_priorities(np.array([[[5, 6, 7]], [[0, 1, 2]]]), np.array([[[1.0, 3.0, 8.0]], [[1.0, 1.0, 1.0]]]))
    fill(buf, 1, start=8)  # overwrites slot 0 (run 0's was forgotten, run 1's had priority 1)
    buf.flush()
    # run 0: the largest stored valid leaf, sqrt(8 + eps), not the forgotten 50's
    assert buf.tree.leaves()[0, 0] == pytest.approx(np.sqrt(P_NEW[2]))
    # run 1: its surviving slots 1..7 hold sqrt(50 + eps) at 3, 4 and 1's elsewhere
    assert buf.tree.leaves()[1, 0] == pytest.approx(np.sqrt(50.0 + 1e-6))


@pytest.mark.parametrize("variant", ["prioritised", "composite", "composite_staging", "composite_per_run_recent"])
def test_update_priorities_with_a_runs_mask_leaves_other_runs_untouched(variant: str) -> None:
    a, b = make(variant, R=2, capacity=30), make(variant, R=2, capacity=30)
    assert isinstance(a, PrioritisedReplay) and isinstance(b, PrioritisedReplay)
    for buf in (a, b):
        fill(buf, 35)
        x = buf.sample(10, 0.5)
        buf.update_priorities(x.indices, torch.rand(x.indices.shape, generator=torch.Generator().manual_seed(1)))
    batch = a.sample(10, 0.5)
    assert np.array_equal(batch.indices.numpy(), b.sample(10, 0.5).indices.numpy())
    a.flush()
    tree0 = a.tree._tree.copy()
    max0 = a.max_priority
    stage0 = a._stage_p.copy() if isinstance(a, CompositeReplay) else None
    td = torch.rand(batch.indices.shape, generator=torch.Generator().manual_seed(2)) * 20
    a.update_priorities(batch.indices, td, runs=np.array([False, True]))
    b.update_priorities(batch.indices, td)  # every run
    L = a.groups
    np.testing.assert_array_equal(a.tree._tree[:L], tree0[:L])  # run 0: bit for bit as before
    np.testing.assert_array_equal(a.max_priority[0], max0[0])
    np.testing.assert_array_equal(a.tree._tree[L:], b.tree._tree[L:])  # run 1: as an unmasked update
    np.testing.assert_array_equal(a.max_priority[1], b.max_priority[1])
    assert not np.array_equal(a.tree._tree[L:], tree0[L:])
    if stage0 is not None:
        assert isinstance(a, CompositeReplay) and isinstance(b, CompositeReplay)
        np.testing.assert_array_equal(a._stage_p[:L], stage0[:L])
        np.testing.assert_array_equal(a._stage_p[L:], b._stage_p[L:])
    u = make("uniform")
    fill(u, 5)
    u.update_priorities(np.zeros((2, 2, 3), np.int64), np.ones((2, 2, 3)), runs=np.array([True, False]))


@pytest.mark.parametrize("variant", ["prioritised", "composite", "composite_staging"])
def test_forgotten_slots_never_get_a_leaf_back(variant: str) -> None:
    buf = make(variant, R=2, capacity=30)
    assert isinstance(buf, PrioritisedReplay)
    fill(buf, 20)
    buf.forget([0])
    fill(buf, 6, start=20)
    old = np.broadcast_to(np.arange(12), (2, 2, 12)).copy()  # slots 0..11: run 0 forgot them
    for runs in (np.array([False, True]), None):
        buf.update_priorities(old, np.full((2, 2, 12), 5.0), runs=runs)
        buf.flush()
        assert (buf.tree.leaves()[:2, :20] == 0).all()
        assert buf.max_priority[0].tolist() == [1.0, 1.0]
    k = buf.recent if isinstance(buf, CompositeReplay) else 0  # a composite batch's first k entries: T
    np.testing.assert_allclose(buf.tree.leaves()[2:, k:12], (5.0 + 1e-6) ** 0.6)  # run 1 took them


def test_composite_recent_part_repeats_the_valid_newest_slots() -> None:
    buf = make("composite", R=2, N=1, capacity=30)  # recent = 4
    fill(buf, 20)
    buf.forget([0])
    fill(buf, 2, start=20)  # run 0 holds slots 20, 21
    b = buf.sample(8, 0.5)
    idx = b.indices.numpy()
    assert idx[0, 0, :4].tolist() == [20, 21, 20, 21]  # ages 1, 0, 1, 0 (oldest..newest order kept)
    assert idx[1, 0, :4].tolist() == [18, 19, 20, 21]
    assert set(idx[0, 0, 4:].tolist()) <= {20, 21}


def test_staged_priorities_of_forgotten_transitions_are_dropped() -> None:
    buf = make("composite_staging", R=2, N=1, capacity=30)  # recent = 4
    assert isinstance(buf, CompositeReplay)
    fill(buf, 10)
    b = buf.sample(8, 0.5)
    buf.update_priorities(b.indices, torch.full((2, 1, 8), 7.0))  # stages 7 for slots 6..9 of both runs
    buf.forget([0])
    assert np.isnan(buf._stage_p[0]).all() and not np.isnan(buf._stage_p[1]).any()
    fill(buf, 4, start=10)  # slots 6..9 leave T
    buf.flush()
    leaves = buf.tree.leaves()
    np.testing.assert_array_equal(leaves[0, :14], 0.0)  # forgotten, and 10..13 in T
    np.testing.assert_allclose(leaves[1, 6:10], (7.0 + 1e-6) ** 0.6)
    fill(buf, 1, start=14)  # slot 10 (post-forget) leaves T: the new-entry priority, run 0's max is 1
    buf.flush()
    assert buf.tree.leaves()[0, 10] == 1.0


def test_flag_returns_to_the_plain_path_once_the_ring_refilled() -> None:
    buf = make("prioritised", capacity=10)
    fill(buf, 12)
    buf.forget([1])
    assert buf._forget_active()
    fill(buf, 9, start=12)
    assert buf._forget_active() and buf.stored().tolist() == [10, 9]
    fill(buf, 1, start=21)
    assert not buf._forget_active() and buf.stored().tolist() == [10, 10]
    buf.sample(4, 0.5)


# ---------------------------------------------------------------------------------------------- checkpoints
@pytest.mark.parametrize("variant", list(VARIANTS))
def test_state_dict_round_trip_resumes_exactly(variant: str) -> None:
    a = make(variant, R=2, capacity=30, seed=7)
    fill(a, 33)
    x = a.sample(10, 0.5)
    a.update_priorities(x.indices, torch.rand(x.indices.shape) + 0.1)
    a.forget([1])
    fill(a, 3, start=33)
    buf = io.BytesIO()
    torch.save(a.state_dict(), buf)
    buf.seek(0)
    state = torch.load(buf, weights_only=True)
    assert state["forgot_at"].tolist() == [0, 33] and state["added"] == 36
    c = make(variant, R=2, capacity=30, seed=99)
    c.load_state_dict(state)
    assert c.stored().tolist() == a.stored().tolist() == [30, 3]
    for t in range(8):
        ba, bc = a.sample(10, 0.6), c.sample(10, 0.6)
        np.testing.assert_array_equal(ba.indices.numpy(), bc.indices.numpy())
        np.testing.assert_array_equal(ba.weights.numpy(), bc.weights.numpy())
        assert (step_at_slot(ba.indices.numpy()[1], 36 + t, 30) >= 33).all()
        td = torch.rand(ba.indices.shape) + 0.1
        a.update_priorities(ba.indices, td)
        c.update_priorities(bc.indices, td)
        for buf_ in (a, c):
            fill(buf_, 1, start=36 + t)


def test_older_checkpoints_without_forget_keys_mean_no_run_forgot() -> None:
    for variant in ("uniform", "prioritised", "composite_staging"):
        a = make(variant, capacity=30)
        fill(a, 12)
        state = a.state_dict()
        del state["forgot_at"], state["added"]
        c = make(variant, capacity=30)
        c.forget([0])
        c.load_state_dict(state)
        assert c.stored().tolist() == [12, 12] and not c._forget_active()
        np.testing.assert_array_equal(a.sample(8, 0.5).indices.numpy(), c.sample(8, 0.5).indices.numpy())


def test_kinds_have_the_methods() -> None:
    for cls in (UniformReplay, PrioritisedReplay, CompositeReplay):
        assert callable(cls.forget) and callable(cls.stored)


@pytest.mark.parametrize("variant", ["prioritised", "composite_staging"])
def test_a_draw_on_a_forgotten_zero_leaf_moves_onto_the_newest_valid_slot(variant: str) -> None:
    # the ring wrapped: after 15 adds to 10 slots ptr = 5; run 0 forgets, then holds slots 5..10 % 10 only
    buf = make(variant, R=2, N=1, capacity=10)
    assert isinstance(buf, PrioritisedReplay)
    fill(buf, 15)
    buf.forget([0])
    fill(buf, 6, start=15)  # run 0: slots 5..9, 0 (ptr = 1); with staging T = slots 7, 8, 9, 0
    buf.flush()
    assert (buf.tree.leaves()[0, 1:5] == 0).all()
    # what float rounding (or the clamp to len - 1) can give: slots on forgotten leaves, here 3
    drawn = np.array([[3, 5, 3], [3, 5, 3]])
    n = len(buf) - (buf.recent if isinstance(buf, CompositeReplay) else 0)
    slots, w, norm = buf._sample_raw_forgetting(drawn.copy(), 1.0, n)
    newest_d = 0 if variant == "prioritised" else 6  # ptr - 1, or D's newest just below T
    assert slots[0].tolist() == [newest_d, 5, newest_d]
    assert slots[1].tolist() == [3, 5, 3]  # run 1 never forgot: as drawn
    assert np.isfinite(w).all() and np.isfinite(norm).all()


def test_sumtree_clear_zeroes_only_the_selected_trees() -> None:
    from macph.buffers.sumtree import SumTree

    t = SumTree(3, 6)
    t.update(np.array([[0, 3, 5]] * 3), np.array([[1.0, 2.0, 3.0], [4.0, 5.0, 6.0], [0.5, 0.25, 0.125]]))
    before = t._tree.copy()
    t.clear(np.array([False, True, False]))
    assert t.total().tolist() == [6.0, 0.0, 0.875]
    assert not t._tree[1].any()
    np.testing.assert_array_equal(t._tree[[0, 2]], before[[0, 2]])
    t.update(np.array([[1]] * 3), np.array([[1.0], [2.0], [3.0]]))  # still a valid tree
    assert t.total().tolist() == [7.0, 2.0, 3.875]
    with pytest.raises(ValueError):
        t.clear(np.array([True]))
