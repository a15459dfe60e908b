"""The replay readings of docs/readings.md, each against a hand-computed case.

Set-up shared by the weight tests: capacity 4, alpha 1, eps ~ 0, priorities 1, 2, 4, 8 at slots 0..3,
so P_i = p_i / 15 and the raw IS weight of slot i at beta = 1 is (|D| P_i)^-1 = 15 / (4 p_i):
slot 0 -> 3.75, slot 1 -> 1.875, slot 2 -> 0.9375, slot 3 -> 0.46875.
"""

from __future__ import annotations

import numpy as np
import pytest
import torch

from macph.buffers import ReplayConfig, make_buffer

OD, AD = 2, 1


def _filled(n: int, **cfg):  # noqa: ANN003, ANN202
    buf = make_buffer(ReplayConfig(kind="composite", alpha=1.0, eps=1e-12, **cfg), 1, 1, OD, AD, seed=0)
    for t in range(n):
        buf.add(np.full((1, 1, OD), t), np.zeros((1, 1, AD)), np.zeros((1, 1)), np.zeros((1, 1, OD)), np.zeros((1, 1)))
    return buf


def _raw(slot: np.ndarray) -> np.ndarray:
    return 15.0 / (4.0 * 2.0**slot)


def _weights(recent_weight: str):  # noqa: ANN202
    buf = _filled(4, capacity=4, recent=1, recent_weight=recent_weight)
    buf.update_priorities(torch.tensor([[[0, 0, 1, 2, 3]]]), torch.tensor([[[9.0, 1.0, 2.0, 4.0, 8.0]]]))
    b = buf.sample(4, 1.0)  # 1 recent (slot 3) + 3 from D
    return b.indices[0, 0].numpy(), b.weights[0, 0].double().numpy()


def test_joint_normalises_recent_and_main_weights_together() -> None:
    idx, w = _weights("joint")
    assert idx[0] == 3  # the newest transition
    d = _raw(idx[1:])
    norm = max(1.0, d.max())
    np.testing.assert_allclose(w, np.concatenate([[1.0 / norm], d / norm]), rtol=1e-6)
    assert w.max() == pytest.approx(1.0)


def test_joint_keeps_recent_at_one_when_every_main_weight_is_below_one() -> None:
    """All D draws with P > 1/|D|: raw weights < 1, so the batch maximum is T's 1 and nothing is rescaled."""
    buf = _filled(4, capacity=4, recent=1, recent_weight="joint")
    buf.update_priorities(torch.tensor([[[0, 0, 1, 2, 3]]]), torch.tensor([[[0.0, 1e-9, 1e-9, 1e-9, 8.0]]]))
    b = buf.sample(4, 1.0)
    idx, w = b.indices[0, 0].numpy(), b.weights[0, 0].double().numpy()
    assert (idx[1:] == 3).all()  # slot 3 holds almost all the mass
    p3 = 8.0 / (8.0 + 3e-9)
    np.testing.assert_allclose(w, [1.0, *[(4 * p3) ** -1] * 3], rtol=1e-6)


def test_one_fixes_recent_at_one_beside_main_weights_over_their_own_max() -> None:
    idx, w = _weights("one")
    d = _raw(idx[1:])
    np.testing.assert_allclose(w, np.concatenate([[1.0], d / d.max()]), rtol=1e-6)


def test_mean_gives_recent_the_mean_of_the_normalised_main_weights() -> None:
    idx, w = _weights("mean")
    d = _raw(idx[1:]) / _raw(idx[1:]).max()
    np.testing.assert_allclose(w, np.concatenate([[d.mean()], d]), rtol=1e-6)


def test_priority_clip_caps_the_td_error_before_eps() -> None:
    buf = _filled(4, capacity=4, recent=1, priority_clip=1.0)
    buf.update_priorities(torch.tensor([[[0, 0, 1, 2, 3]]]), torch.tensor([[[0.0, 0.5, 3.0, -7.0, 1.0]]]))
    np.testing.assert_allclose(buf.tree.leaves(4)[0], [0.5, 1.0, 1.0, 1.0], rtol=1e-9)
    assert buf.max_priority.max() == pytest.approx(1.0)


@pytest.mark.parametrize("rule, expected", [("running_max", 8.0), ("tree_max", 2.0)])
def test_new_priority_running_max_or_stored_max(rule: str, expected: float) -> None:
    """Priorities 8 then overwritten down to 2: the running max remembers 8, the stored max is 2."""
    buf = _filled(4, capacity=8, recent=1, new_priority=rule)
    buf.update_priorities(torch.tensor([[[0, 0, 1, 2, 3]]]), torch.tensor([[[0.0, 8.0, 1.0, 1.0, 1.0]]]))
    buf.update_priorities(torch.tensor([[[0, 0, 1, 2, 3]]]), torch.tensor([[[0.0, 2.0, 1.0, 1.0, 1.0]]]))
    buf.add(np.zeros((1, 1, OD)), np.zeros((1, 1, AD)), np.zeros((1, 1)), np.zeros((1, 1, OD)), np.zeros((1, 1)))
    buf.flush()
    assert buf.tree.leaves(5)[0, 4] == pytest.approx(expected)


def test_staging_keeps_recent_transitions_out_of_the_main_buffer_until_they_leave() -> None:
    """|T| = 2, capacity 8: the two newest slots have leaf 0; a leaving slot carries its last TD error."""
    buf = _filled(5, capacity=8, recent=2, staging=True)
    buf.flush()
    leaves = buf.tree.leaves(5)[0]
    np.testing.assert_allclose(leaves, [1, 1, 1, 0, 0])  # slots 3, 4 are in T: not in D
    b = buf.sample(3, 0.4)
    idx = b.indices[0, 0].numpy()
    assert list(idx[:2]) == [3, 4] and idx[2] in (0, 1, 2)  # D draws only from slots 0..2
    # TD errors 5 (slot 3) and 6 (slot 4) are staged; two more adds push both into D with them
    buf.update_priorities(b.indices, torch.tensor([[[5.0, 6.0, 0.25]]]))
    assert buf.tree.leaves(5)[0, 3] == 0 and buf.tree.leaves(5)[0, 4] == 0
    buf.add(np.zeros((1, 1, OD)), np.zeros((1, 1, AD)), np.zeros((1, 1)), np.zeros((1, 1, OD)), np.zeros((1, 1)))
    buf.flush()
    np.testing.assert_allclose(buf.tree.leaves(6)[0, 3:], [5.0, 0.0, 0.0], rtol=1e-9)
    buf.add(np.zeros((1, 1, OD)), np.zeros((1, 1, AD)), np.zeros((1, 1)), np.zeros((1, 1, OD)), np.zeros((1, 1)))
    buf.flush()
    np.testing.assert_allclose(buf.tree.leaves(7)[0, 3:], [5.0, 6.0, 0.0, 0.0], rtol=1e-9)


def test_staging_state_round_trips() -> None:
    buf = _filled(5, capacity=8, recent=2, staging=True)
    b = buf.sample(3, 0.4)
    buf.update_priorities(b.indices, torch.tensor([[[5.0, 6.0, 0.25]]]))
    again = _filled(0, capacity=8, recent=2, staging=True)
    again.load_state_dict(buf.state_dict())
    for x in (buf, again):
        x.add(np.zeros((1, 1, OD)), np.zeros((1, 1, AD)), np.zeros((1, 1)), np.zeros((1, 1, OD)), np.zeros((1, 1)))
        x.flush()
    np.testing.assert_array_equal(again.tree.leaves(6), buf.tree.leaves(6))


@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"recent_weight": "half"}, "recent_weight"),
        ({"staging": 1}, "staging"),
        ({"priority_clip": -1.0}, "priority_clip"),
        ({"priority_clip": float("inf")}, "priority_clip"),
        ({"new_priority": "max"}, "new_priority"),
    ],
)
def test_reading_switches_are_validated(kwargs: dict, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        ReplayConfig(**kwargs)


def test_tree_max_after_the_ring_wraps_ignores_overwritten_slots() -> None:
    """Capacity 4, priorities 8, 1, 1, 2 at slots 0..3; two adds overwrite slots 0, 1: the largest stored
    priority left is 2 (slot 3), not the overwritten 8."""
    buf = _filled(4, capacity=4, recent=1, new_priority="tree_max")
    buf.update_priorities(torch.tensor([[[0, 0, 1, 2, 3]]]), torch.tensor([[[0.0, 8.0, 1.0, 1.0, 2.0]]]))
    for _ in range(2):
        buf.add(np.zeros((1, 1, OD)), np.zeros((1, 1, AD)), np.zeros((1, 1)), np.zeros((1, 1, OD)), np.zeros((1, 1)))
    buf.flush()
    np.testing.assert_allclose(buf.tree.leaves(4)[0], [2.0, 2.0, 1.0, 2.0], rtol=1e-9)


def test_staging_with_buffer_norm_ignores_the_zero_leaves_of_t() -> None:
    buf = _filled(8, capacity=16, recent=2, staging=True, weight_norm="buffer")
    w = buf.sample(4, 0.4).weights.numpy()
    assert np.isfinite(w).all() and (w > 0).all()


def test_staging_never_hands_out_a_draw_on_a_t_slot() -> None:
    """A mass rounded past the last non-zero leaf is clamped to the newest slot, which is in T: it must
    become D's newest slot instead, with a finite weight."""
    buf = _filled(40, capacity=64, recent=2, staging=True)

    class Edge:
        def random(self, shape):  # noqa: ANN001, ANN202
            return np.full(shape, 1.0 - 2.0**-53)

    buf._rng = Edge()
    b = buf.sample(4, 0.4)
    d = b.indices[0, 0, 2:].numpy()
    assert not np.isin(d, [38, 39]).any() and np.isfinite(b.weights.numpy()).all()


def test_buffers_report_their_own_statistics() -> None:
    """Leaves 1, 2, 4, 8 (alpha 1) in one tree: mean leaf 15 / 4; the running max priority 8."""
    buf = _filled(4, capacity=4, recent=1)
    assert set(buf.stats()) == {"mean_leaf_priority", "max_priority"}
    buf.update_priorities(torch.tensor([[[0, 0, 1, 2, 3]]]), torch.tensor([[[0.0, 1.0, 2.0, 4.0, 8.0]]]))
    s = buf.stats()
    assert s["mean_leaf_priority"] == pytest.approx(15 / 4) and s["max_priority"] == pytest.approx(8.0)
    uniform = make_buffer(ReplayConfig(kind="uniform", capacity=4), 1, 1, OD, AD, seed=0)
    assert uniform.stats() == {}
