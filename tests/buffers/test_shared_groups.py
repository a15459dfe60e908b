"""``groups=1``: one draw per run shared by every agent's batch, priorities the max over agents."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from macph.buffers import ReplayConfig, make_buffer

R, N, OD, AD = 2, 3, 4, 2


def _filled(kind, n=40, **kw):
    buf = make_buffer(ReplayConfig(kind=kind, capacity=64, **kw), R, N, OD, AD, seed=0, groups=1)
    for t in range(n):
        obs = np.full((R, N, OD), t, np.float32) + np.arange(R)[:, None, None] * 1000
        rew = t + np.arange(N)[None, :] * 0.25 + np.arange(R)[:, None] * 1000
        buf.add(obs, np.zeros((R, N, AD)), rew, obs + 1, np.zeros((R, N)))
    return buf


@pytest.mark.parametrize("kind", ["uniform", "prioritised", "composite"])
def test_every_agent_gets_the_runs_one_draw(kind):
    buf = _filled(kind, recent=4) if kind == "composite" else _filled(kind)
    b = buf.sample(8, 0.4)
    assert b.obs.shape == (R, N, 8, N, OD) and b.indices.shape == (R, N, 8)
    assert torch.equal(b.indices, b.indices[:, :1].expand_as(b.indices))
    assert torch.equal(b.obs, b.obs[:, :1].expand_as(b.obs)) and torch.equal(
        b.weights, b.weights[:, :1].expand_as(b.weights)
    )
    # slot s of run r holds obs = s + 1000 r and agent j's reward s + 0.25 j + 1000 r
    s = b.indices.double()
    torch.testing.assert_close(b.obs[..., 0, 0].double(), s + 1000 * torch.arange(R).reshape(R, 1, 1).double())
    want_rew = s + 0.25 * torch.arange(N).reshape(1, N, 1) + 1000 * torch.arange(R).reshape(R, 1, 1)
    torch.testing.assert_close(b.rew.double(), want_rew)


def test_priorities_take_the_max_over_agents():
    buf = _filled("prioritised", alpha=1.0, eps=1e-9)
    idx = torch.tensor([[3, 5], [7, 7]]).reshape(R, 1, 2).expand(R, N, 2)
    td = torch.tensor([[[0.1, 2.0], [0.3, 1.0], [0.2, 0.5]], [[1.0, 4.0], [2.0, 1.0], [3.0, 0.5]]])
    buf.update_priorities(idx, td)
    leaves = buf.tree.leaves(len(buf))
    assert leaves.shape == (R, len(buf))
    assert leaves[0, 3] == pytest.approx(0.3) and leaves[0, 5] == pytest.approx(2.0)
    # run 1 repeats slot 7: the last occurrence keeps its value (max over agents of the 2nd column)
    assert leaves[1, 7] == pytest.approx(4.0)
    assert buf.max_priority.shape == (R, 1)
    with pytest.raises(ValueError, match="shared draw"):
        buf.update_priorities(torch.arange(R * N * 2).reshape(R, N, 2) % 10, torch.ones(R, N, 2))


def test_groups_must_be_one_or_n_and_checkpoints_keep_them():
    with pytest.raises(ValueError, match="groups"):
        make_buffer(ReplayConfig(capacity=8), R, N, OD, AD, seed=0, groups=2)
    shared = _filled("prioritised")
    own = make_buffer(ReplayConfig(kind="prioritised", capacity=64), R, N, OD, AD, seed=0)
    with pytest.raises(ValueError, match="groups"):
        own.load_state_dict(shared.state_dict())
    again = make_buffer(ReplayConfig(kind="prioritised", capacity=64), R, N, OD, AD, seed=0, groups=1)
    again.load_state_dict(shared.state_dict())
    np.testing.assert_array_equal(again.tree.leaves(len(again)), shared.tree.leaves(len(shared)))


def test_groups_must_be_an_int():
    with pytest.raises(ValueError, match="groups"):
        make_buffer(ReplayConfig(capacity=8), R, N, OD, AD, seed=0, groups=3.0)


@pytest.mark.parametrize("kind", ["prioritised", "composite"])
def test_buffer_weight_norm_divides_by_the_largest_possible_weight(kind):
    """Leaves 1, 2, 4, 8 (alpha = 1), beta = 1: P_i = leaf_i / 15 and w_i / max_w = P_min / P_i = 1 / leaf_i."""
    kw = {"recent": 1, "recent_weight": "one"} if kind == "composite" else {}
    cfg = ReplayConfig(kind=kind, capacity=4, alpha=1.0, eps=1e-12, weight_norm="buffer", **kw)
    buf = make_buffer(cfg, 1, 1, OD, AD, seed=0)
    for _ in range(4):
        buf.add(np.zeros((1, 1, OD)), np.zeros((1, 1, AD)), np.zeros((1, 1)), np.zeros((1, 1, OD)), np.zeros((1, 1)))
    buf.update_priorities(torch.arange(4).reshape(1, 1, 4), torch.tensor([[[1.0, 2.0, 4.0, 8.0]]]))
    b = buf.sample(3, 1.0)
    k = 1 if kind == "composite" else 0
    leaf = 2.0 ** b.indices[0, 0, k:].double()
    torch.testing.assert_close(b.weights[0, 0, k:].double(), 1.0 / leaf, rtol=1e-6, atol=0)
    batch_norm = make_buffer(ReplayConfig(kind=kind, capacity=4, alpha=1.0, eps=1e-12, **kw), 1, 1, OD, AD, seed=0)
    batch_norm.load_state_dict(buf.state_dict())
    assert batch_norm.sample(3, 1.0).weights[0, 0, k:].max() == 1.0  # the design's choice: batch max is 1
    with pytest.raises(ValueError, match="weight_norm"):
        ReplayConfig(weight_norm="global")
