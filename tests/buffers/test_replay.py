"""The three replay buffers: shapes, gathering, FIFO, priorities, IS weights, CERB, independence,
checkpoints. Stored values encode (step, run, agent) (see ``_helpers.transition``)."""

from __future__ import annotations

import io

import numpy as np
import pytest
import torch

from macph.buffers import (
    Batch,
    CompositeReplay,
    PrioritisedReplay,
    ReplayBuffer,
    ReplayConfig,
    make_buffer,
)

from ._helpers import ACT, OBS, fill, step_at_slot, transition

KINDS = ("uniform", "prioritised", "composite")


def make(kind: str, R: int = 2, N: int = 3, capacity: int = 50, seed: int = 0, **kw) -> ReplayBuffer:
    cfg = ReplayConfig(kind=kind, capacity=capacity, recent=kw.pop("recent", 8), **kw)
    return make_buffer(cfg, R, N, OBS, ACT, seed=seed)


def check_gathered(batch: Batch, n_added: int, capacity: int) -> None:
    """Every field of every (run, learner, b) entry is the stored transition at its index."""
    R, N, B = batch.indices.shape
    step = step_at_slot(batch.indices.numpy(), n_added, capacity)  # [R, N, B]
    r = np.arange(R)[:, None, None, None]
    j = np.arange(N)[None, None, None, :]
    i = np.arange(N)[None, :, None]
    obs = batch.obs.numpy()
    np.testing.assert_array_equal(obs[..., 0], np.broadcast_to(step[..., None], (R, N, B, N)))
    np.testing.assert_array_equal(obs[..., 1], np.broadcast_to(r, (R, N, B, N)))
    np.testing.assert_array_equal(obs[..., 2], np.broadcast_to(j, (R, N, B, N)))
    np.testing.assert_array_equal(batch.act.numpy()[..., 0], obs[..., 0])
    np.testing.assert_array_equal(batch.next_obs.numpy()[..., 0], obs[..., 0] + 1)
    np.testing.assert_array_equal(batch.rew.numpy(), 100 * step + 10 * np.arange(R)[:, None, None] + i)
    np.testing.assert_array_equal(batch.done.numpy(), (step % 3 == 0).astype(np.float32))


@pytest.mark.parametrize("kind", KINDS)
def test_batch_shapes_dtypes_and_gather(kind: str) -> None:
    buf = make(kind)
    fill(buf, 70)  # wraps the 50-slot ring
    assert len(buf) == 50
    b = buf.sample(20, beta=0.4)
    R, N, B = 2, 3, 20
    assert b.obs.shape == b.next_obs.shape == (R, N, B, N, OBS)
    assert b.act.shape == (R, N, B, N, ACT)
    assert b.rew.shape == b.done.shape == b.weights.shape == b.indices.shape == (R, N, B)
    for x in (b.obs, b.act, b.rew, b.next_obs, b.done, b.weights):
        assert x.dtype == torch.float32 and x.is_contiguous()
    assert b.indices.dtype == torch.int64
    assert torch.all(b.weights > 0) and torch.all(b.weights <= 1)
    check_gathered(b, 70, 50)


def test_add_accepts_torch_and_checks_shapes() -> None:
    buf = make("uniform")
    obs, act, rew, nxt, done = transition(0, 2, 3)
    buf.add(
        torch.from_numpy(obs),
        torch.from_numpy(act),
        torch.from_numpy(rew),
        torch.from_numpy(nxt),
        torch.from_numpy(done),
    )
    assert len(buf) == 1
    with pytest.raises(ValueError, match=r"obs must have shape \[2, 3, 4\], got \[3, 4\]"):
        buf.add(obs[0], act, rew, nxt, done)


@pytest.mark.parametrize("kind", KINDS)
def test_sampling_too_early_raises(kind: str) -> None:
    buf = make(kind)
    fill(buf, 19)
    with pytest.raises(ValueError, match="holds 19 transitions"):
        buf.sample(20, 0.4)
    with pytest.raises(ValueError, match=r"beta must be in \[0, 1\]"):
        buf.sample(10, 1.5)


def test_uniform_only_filled_slots_and_uniform_frequencies() -> None:
    from ._helpers import chi2_critical, chi_square

    buf = make("uniform", R=1, N=1, capacity=1000)
    fill(buf, 30)
    counts = np.zeros(30)
    for _ in range(200):  # B <= len(buffer) is required
        idx = buf.sample(30, 0.4).indices.numpy().ravel()
        assert idx.min() >= 0 and idx.max() < 30
        counts += np.bincount(idx, minlength=30)
    assert chi_square(counts, np.full(30, 1 / 30)) < chi2_critical(29)
    assert buf.sample(30, 1.0).weights.eq(1).all()


def test_fifo_wraparound_overwrites_oldest() -> None:
    buf = make("uniform", R=1, N=2, capacity=5)
    fill(buf, 7)
    assert len(buf) == 5
    seen = set()
    for _ in range(40):
        b = buf.sample(5, 0.4)
        check_gathered(b, 7, 5)
        seen |= set(b.obs[..., 0].unique().tolist())
    assert seen == {2, 3, 4, 5, 6}  # steps 0, 1 were overwritten
    np.testing.assert_array_equal(step_at_slot(np.arange(5), 7, 5), [5, 6, 2, 3, 4])
    np.testing.assert_array_equal(buf._np[:, 0, 0], [5, 6, 2, 3, 4])  # run 0, agent 0, obs[0]


def test_priorities_is_weights_hand_computed() -> None:
    """p = |td| + eps = [1, 4, 9, 16]; alpha 0.5 -> leaves [1, 2, 3, 4], total 10, P = [.1 .2 .3 .4];
    w = (4 P)^-beta / max over the batch."""
    buf = PrioritisedReplay(ReplayConfig(kind="prioritised", capacity=4, alpha=0.5, eps=0.5), 1, 1, OBS, ACT, seed=0)
    fill(buf, 4)
    np.testing.assert_array_equal(buf.max_priority, [[1.0]])
    buf.update_priorities(np.array([[[0, 1, 2, 3]]]), np.array([[[0.5, -3.5, 8.5, 15.5]]]))  # abs taken
    np.testing.assert_array_equal(buf.tree.get(np.array([[0, 1, 2, 3]])), [[1.0, 2.0, 3.0, 4.0]])
    assert buf.tree.total()[0] == 10.0
    np.testing.assert_array_equal(buf.max_priority, [[16.0]])  # stored before the exponent
    # (4 * P)^-0.5 for P = .1, .2, .3, .4
    w_all = np.array([0.4**-0.5, 0.8**-0.5, 1.2**-0.5, 1.6**-0.5])
    np.testing.assert_allclose(w_all, [1.5811388, 1.1180340, 0.9128709, 0.7905694], rtol=1e-6)
    for _ in range(10):
        b = buf.sample(4, beta=0.5)
        idx = b.indices.numpy()[0, 0]
        # stratified: masses in [0,2.5) [2.5,5) [5,7.5) [7.5,10) over cumsum [1, 3, 6, 10]
        assert idx[0] in (0, 1) and idx[1] in (1, 2) and idx[2] in (2, 3) and idx[3] == 3
        np.testing.assert_allclose(b.weights.numpy()[0, 0], w_all[idx] / w_all[idx].max(), rtol=1e-6)
    b = buf.sample(4, beta=1.0)
    idx = b.indices.numpy()[0, 0]
    np.testing.assert_allclose(
        b.weights.numpy()[0, 0], (0.1 * (idx + 1)) ** -1 / (0.1 * (idx.min() + 1)) ** -1, rtol=1e-6
    )
    assert b.weights.numpy()[0, 0].max() == 1.0
    assert buf.sample(4, beta=0.0).weights.eq(1).all()
    # a new transition overwrites slot 0 and enters with the running max: 16^0.5 = 4
    buf.add(*transition(4, 1, 1))
    buf.flush()
    np.testing.assert_array_equal(buf.tree.get(np.array([[0, 1, 2, 3]])), [[4.0, 2.0, 3.0, 4.0]])
    assert buf.tree.total()[0] == 13.0


def test_new_and_overwritten_slots_get_running_max_per_tree() -> None:
    alpha = 0.6
    buf = PrioritisedReplay(ReplayConfig(kind="prioritised", capacity=4, alpha=alpha, eps=1e-6), 1, 2, OBS, ACT, seed=0)
    fill(buf, 4)
    buf.flush()
    np.testing.assert_array_equal(buf.tree.leaves(), np.ones((2, 4)))  # max starts at 1.0
    idx = np.array([[[0, 1], [0, 1]]])
    buf.update_priorities(idx, np.array([[[0.0, 3.0], [0.2, 0.1]]]))
    np.testing.assert_allclose(buf.max_priority, [[3.0 + 1e-6, 1.0]])  # agent 1 never exceeded 1
    np.testing.assert_allclose(buf.tree.get(np.array([[0], [0]]))[:, 0], [1e-6**alpha, 0.2000010**alpha])
    fill(buf, 1, start=4)  # overwrites slot 0 (the oldest)
    buf.flush()
    np.testing.assert_allclose(buf.tree.get(np.array([[0], [0]]))[:, 0], [(3.0 + 1e-6) ** alpha, 1.0])


def test_update_priorities_validation_and_uniform_noop() -> None:
    buf = make("prioritised", capacity=20)
    fill(buf, 10)
    with pytest.raises(ValueError, match=r"\[R=2, N=3, B\]"):
        buf.update_priorities(np.zeros((2, 3, 4), np.int64), np.zeros((2, 3, 5)))
    with pytest.raises(ValueError, match=r"\[0, len=10\)"):
        buf.update_priorities(np.full((2, 3, 1), 10), np.zeros((2, 3, 1)))
    with pytest.raises(ValueError, match="finite"):
        buf.update_priorities(np.zeros((2, 3, 1), np.int64), np.full((2, 3, 1), np.nan))
    u = make("uniform")
    fill(u, 10)
    u.update_priorities(np.zeros((2, 3, 4), np.int64), np.ones((2, 3, 4)))  # accepted, ignored


def test_update_priorities_accepts_batch_tensors() -> None:
    buf = make("prioritised")
    fill(buf, 30)
    b = buf.sample(16, 0.4)
    td = torch.rand(2, 3, 16, requires_grad=True) * 2
    buf.update_priorities(b.indices, td)
    p = np.abs(td.detach().numpy().astype(np.float64)) + 1e-6
    leaves = buf.tree.get(b.indices.numpy().reshape(6, 16))
    # the last write of a slot wins; check the slots that occur once
    flat = b.indices.numpy().reshape(6, 16)
    for t in range(6):
        vals, counts = np.unique(flat[t], return_counts=True)
        once = np.isin(flat[t], vals[counts == 1])
        np.testing.assert_allclose(leaves[t][once], p.reshape(6, 16)[t][once] ** 0.6, rtol=1e-6)


def test_composite_batch_is_recent_plus_prioritised() -> None:
    R, N, cap, k, B = 2, 3, 50, 8, 20
    buf = make("composite", R=R, N=N, capacity=cap, recent=k, recent_weight="one")  # the first reading
    fill(buf, 70)
    # make the D part clearly prioritised: all mass on steps 40 and 41 (slots 40, 41)
    idx = np.broadcast_to(np.arange(cap), (R, N, cap))
    td = np.where((idx == 40) | (idx == 41), 1.0, 0.0)
    # update_priorities skips the first k entries of a row: give it a batch-shaped row
    buf.update_priorities(
        np.concatenate([np.zeros((R, N, k), np.int64), idx], -1), np.concatenate([np.full((R, N, k), 1e6), td], -1)
    )
    assert buf.max_priority.max() < 2.0  # the 1e6 in the recent part was ignored
    b = buf.sample(B, beta=0.6)
    check_gathered(b, 70, cap)
    steps = step_at_slot(b.indices.numpy(), 70, cap)
    # first k entries: the k most recent transitions, oldest to newest, weight 1, for every pair
    np.testing.assert_array_equal(steps[..., :k], np.broadcast_to(np.arange(62, 70), (R, N, k)))
    assert b.weights[..., :k].eq(1).all()
    # the rest: B - k draws from D; slots 40/41 dominate (P = 1/(1 + 48 eps^alpha / 2) each ~ 0.5)
    d = steps[..., k:]
    assert np.isin(d, [40, 41]).mean() > 0.9
    w = b.weights.numpy()[..., k:]
    np.testing.assert_allclose(w.max(axis=-1), 1.0)


def test_composite_update_skips_recent_part() -> None:
    buf = make("composite", R=1, N=1, capacity=50, recent=4)
    fill(buf, 30)
    b = buf.sample(10, 0.4)
    buf.update_priorities(b.indices, torch.full((1, 1, 10), 0.5))
    recent = b.indices.numpy()[0, 0, :4]
    d_part = set(b.indices.numpy()[0, 0, 4:].tolist())
    leaves = buf.tree.get(b.indices.numpy()[0])[0]
    for s, leaf in zip(b.indices.numpy()[0, 0], leaves):
        expected = (0.5 + 1e-6) ** 0.6 if s in d_part else 1.0
        assert leaf == pytest.approx(expected)
    assert np.all(recent == np.arange(26, 30))
    with pytest.raises(ValueError, match="longer than recent=4"):
        buf.update_priorities(b.indices[..., :4], torch.ones(1, 1, 4))


def test_composite_validation_and_early_sampling() -> None:
    buf = make("composite", recent=8)
    fill(buf, 5)  # fewer than |T| transitions: refuse (len < batch_size, and batch_size > |T|)
    with pytest.raises(ValueError, match="holds 5 transitions"):
        buf.sample(10, 0.4)
    fill(buf, 20, start=5)
    with pytest.raises(ValueError, match=r"batch_size > recent \(\|T\| = 8\)"):
        buf.sample(8, 0.4)
    assert buf.sample(9, 0.4).indices.shape == (2, 3, 9)
    with pytest.raises(ValueError, match="recent must be < replay.capacity"):
        ReplayConfig(kind="composite", capacity=8, recent=8)
    with pytest.raises(ValueError, match="CompositeReplay needs replay.kind='composite'"):
        CompositeReplay(ReplayConfig(kind="prioritised"), 1, 1, 2, 2, seed=0)


@pytest.mark.parametrize("kind", KINDS)
def test_runs_are_independent(kind: str) -> None:
    """Run 0's batches are bit-identical whatever run 1 holds (data and priorities), same seed."""
    bufs = [make(kind, R=2, N=2, capacity=40, seed=7) for _ in range(2)]
    for t in range(60):
        for which, buf in enumerate(bufs):
            obs, act, rew, nxt, done = transition(t, 2, 2)
            if which == 1:  # run 1 differs in the second buffer
                obs[1] += 5.0
                rew[1] = -rew[1]
            buf.add(obs, act, rew, nxt, done)
    batches = [[], []]
    for round_ in range(4):
        for which, buf in enumerate(bufs):
            b = buf.sample(16, 0.5)
            batches[which].append(b)
            td = torch.rand(2, 2, 16, generator=torch.Generator().manual_seed(round_))
            if which == 1:
                td[1] = td[1] * 10 + 3  # run 1's priorities differ too
            buf.update_priorities(b.indices, td)
    for b0, b1 in zip(*batches):
        for name in ("obs", "act", "rew", "next_obs", "done", "weights", "indices"):
            torch.testing.assert_close(getattr(b0, name)[0], getattr(b1, name)[0], rtol=0, atol=0)
    assert not torch.equal(batches[0][-1].obs[1], batches[1][-1].obs[1])


@pytest.mark.parametrize("kind", KINDS)
def test_state_dict_round_trip(kind: str) -> None:
    a = make(kind, capacity=32, seed=3)
    fill(a, 45)  # wrapped
    for _ in range(3):
        b = a.sample(12, 0.5)
        a.update_priorities(b.indices, torch.rand(2, 3, 12) + 0.1)
    fill(a, 3, start=45)  # pending max-priority leaves must be part of the state
    blob = io.BytesIO()
    torch.save(a.state_dict(), blob)
    blob.seek(0)
    state = torch.load(blob, weights_only=True)
    c = make(kind, capacity=32, seed=99)  # a different seed: the RNG state comes from the checkpoint
    c.load_state_dict(state)
    assert len(c) == len(a) == 32
    if isinstance(a, PrioritisedReplay):
        np.testing.assert_array_equal(c.tree._tree, a.tree._tree)
    for t in range(3):
        ba, bc = a.sample(12, 0.7), c.sample(12, 0.7)
        for name in ("obs", "act", "rew", "next_obs", "done", "weights", "indices"):
            assert torch.equal(getattr(ba, name), getattr(bc, name)), name
        td = torch.rand(2, 3, 12, generator=torch.Generator().manual_seed(t))
        a.update_priorities(ba.indices, td)
        c.update_priorities(bc.indices, td)
        fill(a, 2, start=48 + 2 * t)
        fill(c, 2, start=48 + 2 * t)


def test_state_dict_saves_only_filled_part_and_checks_shapes() -> None:
    buf = make("composite", capacity=20_000)
    fill(buf, 10)
    blob = io.BytesIO()
    torch.save(buf.state_dict(), blob)
    assert blob.tell() < 50_000  # the whole ring would be 20_000 * 2 * 45 * 4 = 7.2 MB
    state = buf.state_dict()
    assert state["data"].shape == (10, 2, buf.row_width)
    with pytest.raises(ValueError, match="capacity mismatch"):
        make("composite", capacity=30_000).load_state_dict(state)
    with pytest.raises(ValueError, match="kind mismatch"):
        make("prioritised", capacity=20_000).load_state_dict(state)
    # loading a smaller state into a fuller buffer clears the extra slots
    other = make("composite", capacity=20_000)
    fill(other, 50)
    other.load_state_dict(state)
    assert len(other) == 10 and np.all(other._np[10:50] == 0)
    # a buffer may reload its own (memory-sharing) state
    buf.load_state_dict(buf.state_dict())
    check_gathered(buf.sample(9, 0.4), 10, 20_000)
